/*
 * job.h - what the host hands the board (a "job" image that QEMU's generic loader places in
 * RAM at JOB_BASE, standing in for a parameter block in flash) and what the board reports.
 * psmeid_ros/firmware/job.py writes and reads the same layout; all little-endian.
 *
 *   job_header_t, then n_segments x { job_segment_t, n_records x job_record_t }
 *
 * source TABLE: every segment is a stream (trigger_init with its parameters, then its
 * records, one per timer tick: the stand-in for a DMA'd ADC buffer); after each sample the
 * board appends an out_record_t to the out table (after the job, 16-byte aligned), and at
 * the end writes out_header_t + the table to the host file out_name through semihosting.
 * source UART: one segment (parameters, no records); samples arrive as frames on UART0 and
 * each answer goes back on UART0 (pil.c: frame formats).
 */
#ifndef PSMEID_JOB_H
#define PSMEID_JOB_H

#include <stdint.h>

#define JOB_BASE 0x20010000u
#define JOB_END 0x20400000u
#define JOB_MAGIC 0x424A5350u /* "PSJB" */
#define OUT_MAGIC 0x544F5350u /* "PSOT" */
#define JOB_VERSION 1u

#define JOB_SOURCE_TABLE 0u
#define JOB_SOURCE_UART 1u

#define JOB_FLAG_SEMIHOST_EXIT 1u /* test builds under QEMU: end the run through semihosting */

/* Fault injection (tests of the fail-safe paths), at global sample number inject_at. */
#define JOB_INJECT_NONE 0u
#define JOB_INJECT_HANG 1u     /* the sample interrupt never returns: the watchdog must act */
#define JOB_INJECT_BUSFAULT 2u /* a load from an unmapped address: the fault handler */
#define JOB_INJECT_OVERRUN 3u  /* the sample interrupt runs past the next tick: deadline */

/* Board status: why the board went fail-safe (0: it did not). */
#define BOARD_OK 0u
#define BOARD_DEADLINE 1u
#define BOARD_WATCHDOG 2u
#define BOARD_CPU_FAULT 3u
#define BOARD_BAD_JOB 4u

typedef struct {
    uint32_t magic;
    uint32_t version;
    uint32_t source;       /* JOB_SOURCE_* */
    uint32_t flags;        /* JOB_FLAG_* */
    uint32_t timer_reload; /* sample period = timer_reload + 1 PCLK (25 MHz) cycles */
    uint32_t wdog_load;    /* watchdog period, WDOGCLK (25 MHz) cycles */
    uint32_t n_segments;
    uint32_t inject_kind; /* JOB_INJECT_* */
    uint32_t inject_at;
    char out_name[28]; /* semihosting host file for the out table, NUL-terminated */
} job_header_t;        /* 64 bytes */

typedef struct {
    uint32_t detector;
    uint32_t threshold_bits;
    uint32_t debounce;
    uint32_t delay_samples;
    uint32_t max_gap;
    uint32_t stuck_samples;
    uint32_t n_records;
    uint32_t reserved;
} job_segment_t; /* 32 bytes */

typedef struct {
    uint32_t tick;       /* low 32 bits of the sample index */
    uint32_t value_bits; /* the detector input as float32 bits */
} job_record_t;

/* One per sample: the trigger's full state after the step, and the deadline slack. */
typedef struct {
    uint8_t action;
    uint8_t state;
    uint8_t faults;
    uint8_t seen;
    uint32_t count;
    uint32_t k_det;
    uint32_t k_last;
    uint32_t k_release;
    uint32_t same;
    uint32_t duplicates;
    uint32_t last_bits;
    uint32_t value_bits;
    uint32_t delay_remaining;
    uint32_t slack;  /* timer counts (40 ns) left before the next tick when the decision was out */
    uint32_t flags;  /* bit0 the release output (LED0 bit 0) is on after this sample */
} out_record_t;      /* 48 bytes */

typedef struct {
    uint32_t magic;
    uint32_t n_records;  /* records written */
    uint32_t status;     /* BOARD_* */
    uint32_t status_at;  /* global sample number at which the board went fail-safe */
    uint32_t leds;       /* FPGAIO LED0 at the end: bit0 release, bit1 fault */
    uint32_t ticks;      /* timer interrupts taken */
    uint32_t reserved[2];
} out_header_t;          /* 32 bytes */

#endif /* PSMEID_JOB_H */
