/* Logging wrappers of the libm functions the controller calls, for the separate libm-log
 * builds only (never the measured image): linked with -Wl,--wrap=F, each call of F lands in
 * __wrap_F, which calls the library's F and records the argument and result bits. With
 * the same log from the host, adaptive_of.mcu compares glibc and newlib on the very inputs
 * of the run. The list of wrapped functions is generated: libm_wrap_list.h. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "libm_log.h"

int aof_log_on;

static char buf[2 + 64 * (2 + 3 * 16) + 2];
static size_t pos;
static uint32_t sum;

static void put_word(aof_real v) {
  static const char digits[] = "0123456789abcdef";
  uint64_t w;
  size_t b;
  if (sizeof v == 8) {
    uint64_t x;
    memcpy(&x, &v, 8);
    w = x;
  } else {
    uint32_t x;
    memcpy(&x, &v, 4);
    w = x;
  }
  sum += (uint32_t)w + (uint32_t)(w >> 32);
  for (b = 2 * sizeof v; b-- > 0;) buf[pos++] = digits[(w >> (4 * b)) & 0xFu];
}

void aof_log_flush(void) {
  if (pos > 2) {
    buf[pos++] = '\n';
    fwrite(buf, 1, pos, stdout);
  }
  pos = 0;
}

void aof_log_end(void) {
  aof_log_flush();
  printf("k sum_l %lu\n", (unsigned long)sum);
}

/* One record: the function's index (two hex digits), both arguments (0 for a unary
 * function) and the result. */
static void record(unsigned id, aof_real a, aof_real b, aof_real y) {
  if (!aof_log_on) return;
  if (pos == 0) {
    buf[pos++] = 'l';
    buf[pos++] = ':';
  }
  buf[pos++] = "0123456789abcdef"[(id >> 4) & 0xFu];
  buf[pos++] = "0123456789abcdef"[id & 0xFu];
  put_word(a);
  put_word(b);
  put_word(y);
  if (pos + 2 + 3 * 2 * sizeof(aof_real) + 1 >= sizeof buf) aof_log_flush();
}

#define AOF_WRAP1(id, f)                    \
  aof_real __real_##f(aof_real x);          \
  aof_real __wrap_##f(aof_real x);          \
  aof_real __wrap_##f(aof_real x) {         \
    aof_real y = __real_##f(x);             \
    record(id, x, 0, y);                    \
    return y;                               \
  }
#define AOF_WRAP2(id, f)                    \
  aof_real __real_##f(aof_real x, aof_real z); \
  aof_real __wrap_##f(aof_real x, aof_real z); \
  aof_real __wrap_##f(aof_real x, aof_real z) { \
    aof_real y = __real_##f(x, z);          \
    record(id, x, z, y);                    \
    return y;                               \
  }

/* glibc hosts: gcc merges sin(x) and cos(x) into one sincos(x, &s, &c) call, which newlib
 * targets do not get; its two results are logged as the sin and cos calls they replace. */
#define AOF_WRAP_SINCOS(id_sin, id_cos, f)                      \
  void __real_##f(aof_real x, aof_real *s, aof_real *c);        \
  void __wrap_##f(aof_real x, aof_real *s, aof_real *c);        \
  void __wrap_##f(aof_real x, aof_real *s, aof_real *c) {       \
    __real_##f(x, s, c);                                        \
    record(id_sin, x, 0, *s);                                   \
    record(id_cos, x, 0, *c);                                   \
  }

#include "libm_wrap_list.h"
