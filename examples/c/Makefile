# The C-only closed loop of mission 1 and the controller-step benchmark (docs/c-controller.md).
#   make CTRL=<dir written by `python -m runtime export-controller --out <dir>`> [BUILD=<dir>]
# builds $(BUILD)/mission1 (generated model + exported controller; no Python, no CasADi
# runtime), $(BUILD)/bench_step and the reference generator's object (qrm_reference.c).
# The top-level `make c-example` exports and runs both variants.  The flags are
# runtime/export/controller_c.py's STRICT_CFLAGS.
CC     ?= cc
HERE   := $(dir $(abspath $(lastword $(MAKEFILE_LIST))))
MODEL  ?= $(HERE)../../generated/c
CTRL   ?= $(HERE)../../build/c-controller/float64
BUILD  ?= $(CTRL)
OPT    ?= -O2
STRICT := -std=c99 -pedantic -Wall -Wextra -Werror \
          -fno-builtin-sin -fno-builtin-cos -fno-builtin-sinf -fno-builtin-cosf
FLAGS  := $(OPT) $(STRICT) -I$(CTRL) -I$(MODEL)
CTRL_OBJ := $(BUILD)/qrm_controller.o $(BUILD)/qrm_controller_casadi.o

.PHONY: all
all: $(BUILD)/mission1 $(BUILD)/bench_step $(BUILD)/qrm_reference.o

$(BUILD)/qrm_reference.o: $(HERE)qrm_reference.c $(HERE)qrm_reference.h $(CTRL)/qrm_controller.h
	$(CC) $(FLAGS) -I$(HERE) -c $< -o $@

$(BUILD)/%.o: $(CTRL)/%.c $(CTRL)/qrm_controller_config.h $(CTRL)/qrm_controller.h
	$(CC) $(FLAGS) -fstack-usage -c $< -o $@

$(BUILD)/mission1: $(HERE)mission1.c $(MODEL)/qrm_model.c $(CTRL_OBJ)
	$(CC) $(FLAGS) -o $@ $^ -lm

$(BUILD)/bench_step: $(HERE)bench_step.c $(CTRL_OBJ)
	$(CC) $(FLAGS) -o $@ $^ -lm
