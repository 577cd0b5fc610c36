/*
 * semihost.h - the few ARM semihosting calls the QEMU test runs use: trace, writing the out
 * table to a host file, and exit with a status. On hardware without a debugger a semihosting
 * `bkpt` faults, so the application calls these only when the job asks for it
 * (JOB_FLAG_SEMIHOST_EXIT), and a build with -DBOARD_NO_SEMIHOSTING has none at all.
 */
#ifndef PSMEID_SEMIHOST_H
#define PSMEID_SEMIHOST_H

#include <stdint.h>

void semihost_write0(const char *text);
void semihost_write_file(const char *name, const void *data, uint32_t size);
void semihost_exit(uint32_t status);

#endif /* PSMEID_SEMIHOST_H */
