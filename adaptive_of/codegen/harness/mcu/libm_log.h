/* The libm-log builds of the replay (libm_log.c): switch the log on around the replay. */
#ifndef AOF_LIBM_LOG_H
#define AOF_LIBM_LOG_H

#include "replay_controller.h"

extern int aof_log_on;
void aof_log_flush(void);
void aof_log_end(void); /* flush and print the checksum line "k sum_l S" */

#endif
