# make help: one line per target.
PY     := .venv/bin/python
STAMP  := .venv/.installed
OUT    ?= out

.PHONY: help demo test derive lemmas figures bench c-example clean

help:            ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/'

$(STAMP): pyproject.toml
	python3 -m venv .venv
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)   ## derive if stale, run both paper missions, write $(OUT)/ with figures
	$(PY) -m qrm_toolchain.derive generate --if-stale
	$(PY) -m qrm_toolchain.runtime simulate point-stabilization --out $(OUT)
	$(PY) -m qrm_toolchain.runtime simulate pick-and-place --out $(OUT)

test: $(STAMP)   ## run the test suite (CI runs this)
	$(PY) -m pytest -q

derive: $(STAMP) ## regenerate generated/ from models/paper.toml and prove the lemmas
	$(PY) -m qrm_toolchain.derive generate
	$(PY) -m qrm_toolchain.derive check

lemmas: $(STAMP) ## prove the paper's lemmas, write generated/lemmas.json
	$(PY) -m qrm_toolchain.derive check

figures: $(STAMP) ## re-plot $(OUT)/figures from the logged runs
	$(PY) -m qrm_toolchain.runtime figures $(OUT)

bench: $(STAMP)  ## speed ratios against Pinocchio, MuJoCo and CasADi, measured in one run
	$(PY) bench/run.py

c-example: $(STAMP) ## C-only mission 1: export the controller (float64, float32), build examples/c, run
	$(PY) -m qrm_toolchain.runtime export-controller --out build/c-controller/float64
	$(PY) -m qrm_toolchain.runtime export-controller --float32 --out build/c-controller/float32
	$(MAKE) -C examples/c CTRL=$(abspath build/c-controller/float64)
	$(MAKE) -C examples/c CTRL=$(abspath build/c-controller/float32)
	build/c-controller/float64/mission1
	build/c-controller/float32/mission1

clean:           ## remove the venv and outputs
	rm -rf .venv $(OUT)
