/* Replay of recorded encoder counts into the generated controller step.
 *
 * The same file is built for the host (gcc, glibc) and for the Cortex-M image (newlib,
 * -DAOF_MCU): both feed aof_counts[] (AOF_NY counters a sample) to aof_step() and print
 * every command (AOF_NU a sample) as its raw IEEE bits in hex, so adaptive_of.mcu compares
 * the two builds bit for bit. The image
 * also measures each step with SysTick (under QEMU -icount shift=0 the processor clock
 * counts instructions) and the stack high-water mark by painting the stack.
 *
 * Built with -DAOF_LIBM_LOG (and libm_log.c) it only replays, logging every libm call.
 *
 * Output lines: "u:HEX..." commands, "t:HEX..." ticks of each measured step, "e:HEX..."
 * ticks of the empty call, "l:HEX..." libm calls, "k NAME VALUE" scalars. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "replay_controller.h"
#include "replay_counts.h"

#ifdef AOF_LIBM_LOG
#include "libm_log.h"
#elif defined(AOF_MCU)
#include "mcu.h"
#ifndef AOF_REPS
#define AOF_REPS 16 /* timed runs of each step, on copies: 40 / 16 = 2.5 instructions resolution */
#endif
#define AOF_PAINT 0xA5C3E10Fu
#define AOF_CAL 256 /* empty-call measurements */
extern uint32_t __stack_bottom[];
static uint32_t ticks[AOF_N_COUNTS];
static uint32_t empty_ticks[AOF_CAL];
static aof_state scratch;
#endif

static aof_state ctl;
/* Commands are kept until the end so that printing (stdio, semihosting) happens after
 * the stack scan and does not count as the controller's stack. */
static aof_real u_out[AOF_N_COUNTS * AOF_NU];

/* Sample k's counters: AOF_NY of them, row k of aof_counts. */
#define AOF_COUNTS_AT(k) (&aof_counts[(size_t)(k) * AOF_NY])

static char line[2 + 16 * 64 + 2];

/* Lines "TAG:" with n words of `bytes` bytes each, as hex of their bits, then
 * "k sum_TAG S": S, the sum of the 32-bit halves modulo 2^32, lets the reader detect a
 * lost or garbled character of the console. */
static void put_hex(char tag, const void *data, size_t bytes, size_t n) {
  static const char digits[] = "0123456789abcdef";
  const unsigned char *p = (const unsigned char *)data;
  size_t i, pos = 0;
  uint32_t sum = 0;
  for (i = 0; i < n; ++i) {
    size_t b;
    uint64_t w = 0;
    if (pos == 0) {
      line[pos++] = tag;
      line[pos++] = ':';
    }
    /* the word's value, not its memory order: the same text on either endianness */
    if (bytes == 8) {
      uint64_t v;
      memcpy(&v, p + i * 8, 8);
      w = v;
    } else {
      uint32_t v;
      memcpy(&v, p + i * 4, 4);
      w = v;
    }
    sum += (uint32_t)w + (uint32_t)(w >> 32);
    for (b = 2 * bytes; b-- > 0;) line[pos++] = digits[(w >> (4 * b)) & 0xFu];
    if (pos + 2 * bytes + 1 >= sizeof line || i + 1 == n) {
      line[pos++] = '\n';
      fwrite(line, 1, pos, stdout);
      pos = 0;
    }
  }
  printf("k sum_%c %lu\n", tag, (unsigned long)sum);
}

#ifdef AOF_MCU
/* SysTick ticks of AOF_REPS calls of f on copies of the state: the same code path for
 * the step and for the empty call, so their difference is the step's own cost. */
static uint32_t measure(aof_step_fn f, size_t k) {
  uint32_t t0, t1;
  int r;
  aof_real u[AOF_NU];
  t0 = AOF_SYST_CVR;
  for (r = 0; r < AOF_REPS; ++r) {
    scratch = ctl;
    f(&scratch, AOF_COUNTS_AT(k), u);
  }
  t1 = AOF_SYST_CVR;
  return (t0 - t1) & AOF_SYST_MASK; /* a down-counter; the mask handles the reload */
}
#endif

int main(void) {
  size_t k;
#ifdef AOF_MCU
  uint32_t *p, sp, t0, t1, spin_ticks;
  aof_step_fn volatile step_fn = aof_step, empty_fn = aof_empty_step;
  AOF_SYST_RVR = AOF_SYST_MASK;
  AOF_SYST_CVR = 0u;
  AOF_SYST_CSR = 5u; /* ENABLE, CLKSOURCE = processor clock, no interrupt */
  t0 = AOF_SYST_CVR;
  aof_spin(20000u);
  t1 = AOF_SYST_CVR;
  spin_ticks = (t0 - t1) & AOF_SYST_MASK;
  /* Paint the free stack below this frame (main calls nothing while painting), so the
   * scan after the replay finds the deepest word the controller step wrote. */
  __asm__ volatile("mov %0, sp" : "=r"(sp));
  for (p = __stack_bottom; (uintptr_t)p < sp - 16u; ++p) *p = AOF_PAINT;
#endif
  /* The replay proper: nothing but the step, so the stack high-water is the step's. */
  aof_init(&ctl);
#ifdef AOF_LIBM_LOG
  aof_log_on = 1;
#endif
  for (k = 0; k < AOF_N_COUNTS; ++k) aof_step(&ctl, AOF_COUNTS_AT(k), &u_out[k * AOF_NU]);
#ifdef AOF_LIBM_LOG
  aof_log_on = 0;
  aof_log_end();
#endif
#ifdef AOF_MCU
  for (p = __stack_bottom; *p == AOF_PAINT; ++p) {
  }
  /* Second pass for the timing: each sample's step measured on copies of the state it
   * starts from, then applied for real (not timed) to move on. */
  for (k = 0; k < AOF_CAL; ++k) empty_ticks[k] = measure(empty_fn, k % AOF_N_COUNTS);
  aof_init(&ctl);
  for (k = 0; k < AOF_N_COUNTS; ++k) {
    aof_real u[AOF_NU];
    ticks[k] = measure(step_fn, k);
    aof_step(&ctl, AOF_COUNTS_AT(k), u);
  }
  printf("k stack_used %lu\n", (unsigned long)(sp - (uintptr_t)p));
  printf("k stack_size %lu\n", (unsigned long)(sp - (uintptr_t)__stack_bottom));
  printf("k spin_insns 40000\nk spin_ticks %lu\n", (unsigned long)spin_ticks);
  printf("k reps %d\n", AOF_REPS);
  put_hex('t', ticks, sizeof ticks[0], AOF_N_COUNTS);
  put_hex('e', empty_ticks, sizeof empty_ticks[0], AOF_CAL);
#endif
  printf("k state_bytes %lu\nk real_bytes %lu\nk fault %lu\n", (unsigned long)sizeof ctl,
         (unsigned long)sizeof(aof_real), (unsigned long)ctl.fault);
  put_hex('u', u_out, sizeof u_out[0], AOF_N_COUNTS * AOF_NU);
  printf("k done 1\n");
  return fflush(stdout) == 0 ? 0 : 1;
}
