# make help: one line per target.
PY     := .venv/bin/python
QRM    := .venv/bin/qrm
STAMP  := .venv/.installed-dev
RUN_STAMP := .venv/.installed-runtime
OUT    ?= out

.PHONY: help demo test lint docs derive lemmas figures bench bench-derivatives c-example wheel-check clean

help:            ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/'

# Two installs into the one .venv: the runtime alone (what `make demo` needs: numpy, scipy, casadi, daqp,
# matplotlib, tqdm), and everything (the [dev] extra: the derivation, the tests, the references).
$(RUN_STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv .venv
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e .
	touch $(RUN_STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv .venv
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP) $(RUN_STAMP)

demo: $(RUN_STAMP)   ## run both paper missions with the checked-in generated/ (runtime only), write $(OUT)/ with figures
	$(QRM) simulate point-stabilization --out $(OUT)
	$(QRM) simulate pick-and-place --out $(OUT)

# The suite on TEST_WORKERS processes (pytest-xdist; 0: in this process).  The tests share
# only the content-addressed caches, whose entries are written atomically.
TEST_WORKERS ?= 2
test: $(STAMP)   ## run the test suite (CI runs this)
	$(PY) -m pytest -q -n $(TEST_WORKERS)

# mypy reads the package from $(TYPECHECK) (pyproject [tool.mypy]): symlinks laying the
# checkout's folders out as the installed package (pyproject's package-dir), since mypy does
# not follow the editable install's import hook.  Every check runs; any failure fails lint.
TYPECHECK := build/typecheck/qrm_toolchain
PACKAGE_DIRS := import tomllib; dirs = tomllib.load(open("pyproject.toml", "rb"))["tool"]["setuptools"]["package-dir"]; \
	print(*(folder for name, folder in dirs.items() if name.count(".") == 1))

lint: $(STAMP)   ## ruff check, ruff format --check, mypy (strict on formats/ and the runtime API), vulture (CI runs this)
	@rm -rf $(TYPECHECK) && mkdir -p $(TYPECHECK)
	@for f in qrm_toolchain/*.py qrm_toolchain/py.typed; do ln -s ../../../$$f $(TYPECHECK)/; done
	@for d in $$($(PY) -c '$(PACKAGE_DIRS)'); do ln -s ../../../$$d $(TYPECHECK)/$$d; done
	@status=0; for check in "ruff check ." "ruff format --check --output-format concise ." "mypy" "vulture"; do \
		echo "lint: $$check"; .venv/bin/$$check || status=1; done; exit $$status

# The site (mkdocs.yml): every warning an error -- a link to a missing page or anchor, a
# docstring object the API reference cannot find.  Its hooks lay the package out for the reader.
docs: $(STAMP)   ## build the documentation site from docs/ into build/site (strict: warnings fail; CI runs this)
	NO_MKDOCS_2_WARNING=1 .venv/bin/mkdocs build --strict --quiet

derive: $(STAMP) ## regenerate generated/ from models/paper.toml and prove the lemmas
	$(QRM) derive generate
	$(QRM) derive check

lemmas: $(STAMP) ## prove the paper's lemmas, write generated/lemmas.json
	$(QRM) derive check

figures: $(RUN_STAMP) ## re-plot $(OUT)/figures from the logged runs
	$(QRM) figures $(OUT)

bench: $(STAMP)  ## speed ratios against Pinocchio, MuJoCo, CasADi and Crocoddyl, measured in one run
	$(PY) bench/run.py
	$(PY) bench/sweep_scale.py
	$(PY) bench/sweep_bench.py
	$(PY) bench/plan_bench.py
	$(PY) bench/nmpc_bench.py

bench-derivatives: $(STAMP)  ## make bench's derivatives part alone (bench/derivatives.py)
	$(PY) bench/derivatives.py

c-example: $(STAMP) ## C-only mission 1: export the controller (float64, float32), build examples/c, run
	$(QRM) export-controller --out build/c-controller/float64
	$(QRM) export-controller --float32 --out build/c-controller/float32
	$(MAKE) -C examples/c CTRL=$(abspath build/c-controller/float64)
	$(MAKE) -C examples/c CTRL=$(abspath build/c-controller/float32)
	build/c-controller/float64/mission1
	build/c-controller/float32/mission1

wheel-check: $(STAMP) ## build sdist + wheel, install the wheel in a fresh venv, run mission 1 and derive check outside the checkout
	.ci/wheel-check

clean:           ## remove the venv and outputs
	rm -rf .venv $(OUT)
