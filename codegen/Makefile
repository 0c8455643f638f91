# Build the 1 kHz target loop around the generated controller, with the strict flags.
#   make -C codegen                       # cmg_rotor, double and float, from ../generated
#   make -C codegen DESIGN=mine GEN=/path # another design's generated folder
DESIGN ?= cmg_rotor
GEN ?= ../generated
BUILD ?= build
CC ?= gcc
STRICT = -std=c99 -pedantic -Wall -Wextra -Werror -Wconversion -ffp-contract=off
CFLAGS ?= -O2
LDLIBS = -lm

DOUBLE_DIR = $(GEN)/$(DESIGN)_double
FLOAT_DIR = $(GEN)/$(DESIGN)_float
LOOP_SRC = loop.c plant.c

all: $(BUILD)/$(DESIGN)_loop $(BUILD)/$(DESIGN)_loop_float

$(BUILD):
	mkdir -p $(BUILD)

$(BUILD)/$(DESIGN)_loop: $(LOOP_SRC) plant.h $(wildcard $(DOUBLE_DIR)/*) | $(BUILD)
	$(CC) $(STRICT) $(CFLAGS) -I$(DOUBLE_DIR) -I. -o $@ $(LOOP_SRC) $(DOUBLE_DIR)/$(DESIGN).c $(DOUBLE_DIR)/$(DESIGN)_law.c $(LDLIBS)

$(BUILD)/$(DESIGN)_loop_float: $(LOOP_SRC) plant.h $(wildcard $(FLOAT_DIR)/*) | $(BUILD)
	$(CC) $(STRICT) -Wdouble-promotion $(CFLAGS) -I$(FLOAT_DIR) -I. -o $@ $(LOOP_SRC) $(FLOAT_DIR)/$(DESIGN).c $(FLOAT_DIR)/$(DESIGN)_law.c $(LDLIBS)

clean:
	rm -rf $(BUILD)

.PHONY: all clean
