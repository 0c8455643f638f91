# Build the fixed-step target loop around a generated controller, with the strict flags.
#   make -C <this folder> DESIGN=mine GEN=/path/to/generated [BUILD=...]
# GEN holds <design>_double/ and <design>_float/ as `adaptive-of codegen` writes them (and <design>_q31/
# for `make .../<design>_loop_q31`, the fixed-point controller: `adaptive-of codegen <design> --real q31`).
DESIGN ?= cmg_rotor
GEN ?= ../generated
BUILD ?= build
HARNESS ?= .
CC ?= gcc
# the strict flags, defined once for the Makefile and the Python tools alike
STRICT := $(shell cat $(HARNESS)/strict.flags)
# whole-program optimisation: the law and the plant inline into the loop (+13 % closed-loop steps/s, the same bits)
CFLAGS ?= -O2 -flto
LDLIBS = -lm

DOUBLE_DIR = $(GEN)/$(DESIGN)_double
FLOAT_DIR = $(GEN)/$(DESIGN)_float
Q31_DIR = $(GEN)/$(DESIGN)_q31
LOOP = $(HARNESS)/loop.c
LOOP_IO = $(HARNESS)/loop_io.h $(HARNESS)/aof_dac.h
BATCH = $(HARNESS)/batch.c
POINTS = $(HARNESS)/points.c
BOXCHECK = $(HARNESS)/boxcheck.c

all: $(BUILD)/$(DESIGN)_loop $(BUILD)/$(DESIGN)_loop_float $(if $(wildcard $(Q31_DIR)),$(BUILD)/$(DESIGN)_loop_q31)

$(BUILD):
	mkdir -p $(BUILD)

$(BUILD)/$(DESIGN)_loop: $(LOOP) $(LOOP_IO) $(wildcard $(DOUBLE_DIR)/* $(DOUBLE_DIR)/sim/*) | $(BUILD)
	$(CC) $(STRICT) $(CFLAGS) -I$(DOUBLE_DIR) -I$(DOUBLE_DIR)/sim -o $@ $(LOOP) \
	  $(DOUBLE_DIR)/$(DESIGN).c $(DOUBLE_DIR)/$(DESIGN)_law.c $(DOUBLE_DIR)/sim/$(DESIGN)_plant.c $(LDLIBS)

$(BUILD)/$(DESIGN)_loop_float: $(LOOP) $(LOOP_IO) $(wildcard $(FLOAT_DIR)/* $(FLOAT_DIR)/sim/*) | $(BUILD)
	$(CC) $(STRICT) -Wdouble-promotion $(CFLAGS) -I$(FLOAT_DIR) -I$(FLOAT_DIR)/sim -o $@ $(LOOP) \
	  $(FLOAT_DIR)/$(DESIGN).c $(FLOAT_DIR)/$(DESIGN)_law.c $(FLOAT_DIR)/sim/$(DESIGN)_plant.c $(LDLIBS)

# the fixed-point controller (integers only) in the same loop
$(BUILD)/$(DESIGN)_loop_q31: $(LOOP) $(LOOP_IO) $(wildcard $(Q31_DIR)/* $(Q31_DIR)/sim/*) | $(BUILD)
	$(CC) $(STRICT) $(CFLAGS) -I$(Q31_DIR) -I$(Q31_DIR)/sim -o $@ $(LOOP) \
	  $(Q31_DIR)/$(DESIGN).c $(Q31_DIR)/$(DESIGN)_law.c $(Q31_DIR)/sim/$(DESIGN)_plant.c $(LDLIBS)

# the Monte Carlo batch (harness/batch.c): many runs of the same loop in one process, metrics in C
$(BUILD)/$(DESIGN)_batch: $(BATCH) $(LOOP_IO) $(wildcard $(DOUBLE_DIR)/* $(DOUBLE_DIR)/sim/*) | $(BUILD)
	$(CC) $(STRICT) $(CFLAGS) -I$(DOUBLE_DIR) -I$(DOUBLE_DIR)/sim -o $@ $(BATCH) \
	  $(DOUBLE_DIR)/$(DESIGN).c $(DOUBLE_DIR)/$(DESIGN)_law.c $(DOUBLE_DIR)/sim/$(DESIGN)_plant.c $(LDLIBS)

# the step at given states (harness/points.c): the round-off measurement of prove-c --roundoff
$(BUILD)/$(DESIGN)_points: $(POINTS) $(wildcard $(DOUBLE_DIR)/* $(DOUBLE_DIR)/sim/*) | $(BUILD)
	$(CC) $(STRICT) $(CFLAGS) -I$(DOUBLE_DIR) -I$(DOUBLE_DIR)/sim -o $@ $(POINTS) \
	  $(DOUBLE_DIR)/$(DESIGN).c $(DOUBLE_DIR)/$(DESIGN)_law.c $(LDLIBS)

$(BUILD)/$(DESIGN)_points_float: $(POINTS) $(wildcard $(FLOAT_DIR)/* $(FLOAT_DIR)/sim/*) | $(BUILD)
	$(CC) $(STRICT) -Wdouble-promotion $(CFLAGS) -I$(FLOAT_DIR) -I$(FLOAT_DIR)/sim -o $@ $(POINTS) \
	  $(FLOAT_DIR)/$(DESIGN).c $(FLOAT_DIR)/$(DESIGN)_law.c $(LDLIBS)

# the check of a certificate's proof (harness/boxcheck.c): runs from given states against the generated monitor
$(BUILD)/$(DESIGN)_boxcheck: $(BOXCHECK) $(LOOP_IO) $(wildcard $(DOUBLE_DIR)/* $(DOUBLE_DIR)/sim/*) | $(BUILD)
	$(CC) $(STRICT) $(CFLAGS) -I$(DOUBLE_DIR) -I$(DOUBLE_DIR)/sim -o $@ $(BOXCHECK) \
	  $(DOUBLE_DIR)/$(DESIGN).c $(DOUBLE_DIR)/$(DESIGN)_law.c $(DOUBLE_DIR)/sim/$(DESIGN)_plant.c \
	  $(DOUBLE_DIR)/sim/$(DESIGN)_monitor.c $(LDLIBS)

# ... around the float step (the monitor stays double): the check of a proof that took the float round-off in
$(BUILD)/$(DESIGN)_boxcheck_float: $(BOXCHECK) $(LOOP_IO) $(wildcard $(FLOAT_DIR)/* $(FLOAT_DIR)/sim/*) | $(BUILD)
	$(CC) $(STRICT) -Wdouble-promotion $(CFLAGS) -I$(FLOAT_DIR) -I$(FLOAT_DIR)/sim -o $@ $(BOXCHECK) \
	  $(FLOAT_DIR)/$(DESIGN).c $(FLOAT_DIR)/$(DESIGN)_law.c $(FLOAT_DIR)/sim/$(DESIGN)_plant.c \
	  $(FLOAT_DIR)/sim/$(DESIGN)_monitor.c $(LDLIBS)

clean:
	rm -rf $(BUILD)

.PHONY: all clean
