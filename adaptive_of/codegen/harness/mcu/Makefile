# Build the Cortex-M replay image and its host twin around a generated controller, with the strict flags.
#   make PREFIX=cmg_rotor REAL=float CPU_FLAGS="-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard"
# run in a folder holding the controller (<PREFIX>.c, <PREFIX>_law.c, its headers), this folder's files,
# strict.flags, replay_controller.h and replay_counts.{c,h} (adaptive-of mcu writes them: verify/mcu.py).
#   host_replay, replay.elf      the replay on the host and on the board (-fstack-usage: <PREFIX>*.su)
#   host_libm, libm.elf          the same with every libm call logged (WRAP: -Wl,--wrap=f ..., libm_wrap_list.h)
PREFIX ?= controller
REAL ?= float
CPU_FLAGS ?= -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
ARM_CC ?= arm-none-eabi-gcc
HOST_CC ?= gcc
WRAP ?=
HOST_WRAP ?=
# -ffp-contract=off (in strict.flags) on both sides: a fused multiply-add on one side only differs in the last bit
STRICT := $(shell cat strict.flags) $(if $(filter float,$(REAL)),-Wdouble-promotion) -O2
ARM = $(ARM_CC) $(STRICT) $(CPU_FLAGS) -ffunction-sections -fdata-sections -I.
# our own Reset_Handler (startup.c) and linker script; newlib-nano with semihosting for the output
LINK = -nostartfiles -Tmcu.ld --specs=nano.specs --specs=rdimon.specs -Wl,--gc-sections
CONTROLLER = $(PREFIX).c $(PREFIX)_law.c
OBJS = $(CONTROLLER:.c=.o)
HOST_OBJS = $(addprefix host_,$(OBJS))
REPLAY = replay.c replay_counts.c

all: host_replay replay.elf

# relative paths and no -g, so nothing in the objects depends on the folder they are built in
host_%.o: %.c
	$(HOST_CC) $(STRICT) -I. -c $< -o $@

$(OBJS): %.o: %.c
	$(ARM) -fstack-usage -c $< -o $@

host_replay: $(REPLAY) $(HOST_OBJS)
	$(HOST_CC) $(STRICT) -I. -o $@ $(REPLAY) $(HOST_OBJS) -lm

replay.elf: startup.c measure.c $(REPLAY) $(OBJS) mcu.ld
	$(ARM) -DAOF_MCU -o $@ startup.c measure.c $(REPLAY) $(OBJS) $(LINK) -Wl,-Map=replay.map -lm

# separate builds, so that the wrappers cost the measured image nothing
host_libm: replay.c libm_log.c replay_counts.c $(HOST_OBJS) libm_wrap_list.h
	$(HOST_CC) $(STRICT) -DAOF_LIBM_LOG $(WRAP) $(HOST_WRAP) -I. -o $@ replay.c libm_log.c replay_counts.c \
	  $(HOST_OBJS) -lm

libm.elf: startup.c replay.c libm_log.c replay_counts.c $(OBJS) mcu.ld libm_wrap_list.h
	$(ARM) -DAOF_LIBM_LOG $(WRAP) -o $@ startup.c replay.c libm_log.c replay_counts.c $(OBJS) $(LINK) -lm

clean:
	rm -f host_replay replay.elf replay.map host_libm libm.elf *.o *.su

.PHONY: all clean
