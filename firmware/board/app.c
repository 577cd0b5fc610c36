/*
 * app.c - the trigger as an MCU application on mps2-an385 (Cortex-M3) / mps2-an386 (M4F).
 *
 * Interrupt driven: CMSDK timer 0 interrupts at the sample rate; each interrupt kicks the
 * watchdog, takes the next sample from the sample source, runs trigger_step(), drives the
 * release output and hands the decision to the sink. Nothing else runs but a WFI loop.
 *
 *   sample source   TABLE: the job's records in RAM (a DMA'd ADC buffer's stand-in), one
 *                   per tick; UART: frames received on UART0 by its RX interrupt into a
 *                   ring buffer, at most one taken per tick (none arrived: the tick idles)
 *   release output  FPGAIO LED0 bit 0 (the MPS2 user LED register, which QEMU models and
 *                   reads back; the 0x40010000 CMSDK GPIO block is not modelled by QEMU 7.2)
 *   fault flag      FPGAIO LED0 bit 1
 *   watchdog        CMSDK watchdog, reloaded by every timer interrupt; its first expiry
 *                   (the sample interrupt stopped) raises NMI -> fail-safe
 *   deadline        the timer must not expire again before the decision is out: checked at
 *                   the end of every sample interrupt (timer interrupt pending again) ->
 *                   fail-safe. Slack = the timer's VALUE when the decision was out.
 *   fail-safe       release output off, fault flag on, no further trigger_step(); the
 *                   board reports why (UART frame 'F' / out header) and, in QEMU test
 *                   runs (JOB_FLAG_SEMIHOST_EXIT), ends the run through semihosting.
 *
 * UART frames (little-endian):
 *   host -> board  'S' u32 tick, u32 value float32 bits          (9 bytes): a sample
 *                  'E'                                             (1 byte): end the run
 *   board -> host  'R' u8 version, u16 0                           (4 bytes): ready
 *                  'D' u8 action, u8 state, u8 faults, u32 count, u32 k_det, u32 k_last,
 *                      u32 value bits, u32 slack                  (24 bytes): a decision,
 *                      sent by the background loop after the interrupt filled it
 *                  'F' u8 BOARD_* status, u16 0                    (4 bytes): fail-safe
 * No heap, no libc (freestanding; see libc_min.c), semihosting only for trace and exit.
 */
#include <stdint.h>

#include "../trigger.h"
#include "job.h"
#include "mps2.h"
#include "semihost.h"

#define LED_RELEASE 1u
#define LED_FAULT 2u
#define RX_RING 256u /* power of two */

static trigger_state_t trig;
static const job_header_t *job;
static const job_segment_t *seg;
static const job_record_t *rec;
static uint32_t seg_left;  /* segments after the current one */
static uint32_t rec_left;  /* records left in the current segment */
static out_header_t *out_hdr;
static out_record_t *out_rec;
static uint32_t out_cap;
static uint32_t sample_no; /* samples stepped, all segments */
static volatile uint32_t done;
static volatile uint32_t board_status;
static volatile uint32_t ticks;

/* The last decision for the host (UART source): filled by the timer interrupt, sent by the
 * background loop (thread mode, preempted by every tick), so the reply's UART time is not
 * the sample interrupt's. One slot: the host sends the next sample only after the reply. */
static volatile uint32_t reply[6];
static volatile uint32_t reply_full;

static volatile uint8_t rx_ring[RX_RING];
static volatile uint32_t rx_head; /* written by the UART RX interrupt only */
static volatile uint32_t rx_tail; /* written by the timer interrupt only */

static void uart_put(uint8_t b)
{
    while ((UART0_STATE & 1u) != 0u) {
    }
    UART0_DATA = b;
}

static void uart_put32(uint32_t v)
{
    uart_put((uint8_t)v);
    uart_put((uint8_t)(v >> 8));
    uart_put((uint8_t)(v >> 16));
    uart_put((uint8_t)(v >> 24));
}

static void uart_frame4(uint8_t kind, uint8_t arg)
{
    uart_put(kind);
    uart_put(arg);
    uart_put(0u);
    uart_put(0u);
}

static void finish(uint32_t exit_status)
{
    TIMER0_CTRL = 0u;
    if (out_hdr != 0) {
        out_hdr->magic = OUT_MAGIC;
        out_hdr->status = board_status;
        out_hdr->leds = FPGAIO_LED0;
        out_hdr->ticks = ticks;
    }
    if (job != 0 && (job->flags & JOB_FLAG_SEMIHOST_EXIT) != 0u) {
        if (job->source == JOB_SOURCE_TABLE && out_hdr != 0) {
            semihost_write_file(job->out_name, out_hdr,
                                sizeof *out_hdr + out_hdr->n_records * sizeof *out_rec);
        }
        semihost_exit(exit_status);
    }
}

/* Enter the fail-safe state: no release, fault flag, report. Callable from any handler. */
void board_failsafe(uint32_t why)
{
    FPGAIO_LED0 = LED_FAULT; /* release output off first */
    if (board_status == BOARD_OK) {
        board_status = why;
        if (out_hdr != 0) {
            out_hdr->status_at = sample_no;
        }
        if (job != 0 && job->source == JOB_SOURCE_UART) {
            uart_frame4('F', (uint8_t)why);
        }
    }
    done = 1u;
}

/* The fault handlers (startup.c) end here: fail-safe, then (QEMU tests) exit 70. */
void board_fault(uint32_t why)
{
    board_failsafe(why);
    finish(70u);
}

/* The next record of the job; at a segment's end, this tick re-initialises the trigger
 * with the next segment's parameters instead (a configuration tick, no sample). */
static int next_table(job_record_t *r)
{
    if (rec_left == 0u) {
        if (seg_left == 0u) {
            done = 1u;
            return 0;
        }
        seg = (const job_segment_t *)(const void *)rec;
        rec = (const job_record_t *)(const void *)(seg + 1);
        rec_left = seg->n_records;
        --seg_left;
        {
            trigger_params_t p;
            float thr;
            uint32_t bits = seg->threshold_bits;
            __builtin_memcpy(&thr, &bits, sizeof thr);
            p.detector = seg->detector;
            p.threshold = thr;
            p.debounce = seg->debounce;
            p.delay_samples = seg->delay_samples;
            p.max_gap = seg->max_gap;
            p.stuck_samples = seg->stuck_samples;
            if (trigger_init(&trig, &p) != TRIGGER_OK) {
                board_failsafe(BOARD_BAD_JOB);
            }
        }
        return 0;
    }
    *r = *rec++;
    --rec_left;
    return 1;
}

static uint32_t rx_byte(uint32_t i)
{
    return rx_ring[(rx_tail + i) & (RX_RING - 1u)];
}

static int next_uart(job_record_t *r)
{
    for (;;) {
        const uint32_t avail = rx_head - rx_tail;
        if (avail == 0u) {
            return 0;
        }
        if (rx_byte(0u) == 'E') {
            rx_tail += 1u;
            done = 1u;
            return 0;
        }
        if (rx_byte(0u) != 'S') {
            rx_tail += 1u; /* resynchronise on the next frame start */
            continue;
        }
        if (avail < 9u) {
            return 0;
        }
        r->tick = rx_byte(1u) | rx_byte(2u) << 8 | rx_byte(3u) << 16 | rx_byte(4u) << 24;
        r->value_bits = rx_byte(5u) | rx_byte(6u) << 8 | rx_byte(7u) << 16 | rx_byte(8u) << 24;
        rx_tail += 9u;
        return 1;
    }
}

void UART0RX_Handler(void)
{
    UART0_INTSTATUS = 2u; /* clear RX interrupt */
    while ((UART0_STATE & 2u) != 0u) {
        rx_ring[rx_head & (RX_RING - 1u)] = (uint8_t)UART0_DATA;
        rx_head += 1u;
    }
}

static void inject(uint32_t kind)
{
    if (kind == JOB_INJECT_HANG) {
        for (;;) {
        }
    }
    if (kind == JOB_INJECT_BUSFAULT) {
        (void)REG32(0xFFFFFFF0u);
    }
    if (kind == JOB_INJECT_OVERRUN) {
        while ((TIMER0_INTSTATUS & 1u) == 0u) {
        }
    }
}

void TIMER0_Handler(void)
{
    job_record_t r;
    float x;
    int action;
    uint32_t slack;
    TIMER0_INTSTATUS = 1u; /* acknowledge this tick */
    WDOG_LOCK = WDOG_UNLOCK_KEY; /* kick: a locked watchdog ignores every other write */
    WDOG_INTCLR = 1u;            /* clears the interrupt and reloads the counter */
    WDOG_LOCK = 0u;
    ticks += 1u;
    if (done) {
        return;
    }
    if (!(job->source == JOB_SOURCE_TABLE ? next_table(&r) : next_uart(&r))) {
        return; /* no sample this tick */
    }
    if (job->inject_kind != JOB_INJECT_NONE && sample_no == job->inject_at) {
        inject(job->inject_kind);
    }
    __builtin_memcpy(&x, &r.value_bits, sizeof x);
    action = trigger_step(&trig, r.tick, x);
    if (action == TRIGGER_ACTION_RELEASE) {
        FPGAIO_LED0 = LED_RELEASE;
    }
    slack = TIMER0_VALUE; /* the decision is out: counts left to the next tick */
    if ((TIMER0_INTSTATUS & 1u) != 0u) {
        slack = 0u; /* already expired (VALUE has reloaded) */
    }
    if (job->source == JOB_SOURCE_TABLE) {
        if (out_hdr->n_records < out_cap) {
            out_record_t *o = &out_rec[out_hdr->n_records];
            o->action = (uint8_t)action;
            o->state = (uint8_t)trig.state;
            o->faults = (uint8_t)trig.faults;
            o->seen = (uint8_t)trig.seen;
            o->count = trig.count;
            o->k_det = trig.k_det;
            o->k_last = trig.k_last;
            o->k_release = trig.k_release;
            o->same = trig.same;
            o->duplicates = trig.duplicates;
            o->last_bits = trig.last_bits;
            __builtin_memcpy(&o->value_bits, &trig.value, sizeof o->value_bits);
            o->delay_remaining = trigger_delay_remaining(&trig);
            o->slack = slack;
            o->flags = FPGAIO_LED0 & LED_RELEASE;
            out_hdr->n_records += 1u;
        }
    } else {
        uint32_t v;
        __builtin_memcpy(&v, &trig.value, sizeof v);
        reply[0] = (uint32_t)'D' | (uint32_t)action << 8 | trig.state << 16 | trig.faults << 24;
        reply[1] = trig.count;
        reply[2] = trig.k_det;
        reply[3] = trig.k_last;
        reply[4] = v;
        reply[5] = slack;
        reply_full = 1u;
    }
    if ((TIMER0_INTSTATUS & 1u) != 0u) {
        board_failsafe(BOARD_DEADLINE); /* the next tick came before this one was done */
    }
    sample_no += 1u;
}

/* Watchdog first expiry: the sample interrupt has not run for a watchdog period. */
void NMI_Handler(void)
{
    board_failsafe(BOARD_WATCHDOG);
    finish(71u);
    for (;;) {
    }
}

int main(void)
{
    job = (const job_header_t *)JOB_BASE;
    FPGAIO_LED0 = 0u;
    if (job->magic != JOB_MAGIC || job->version != JOB_VERSION || job->n_segments == 0u
        || job->timer_reload < 16u) {
        board_failsafe(BOARD_BAD_JOB);
        finish(2u);
        for (;;) {
        }
    }
    seg_left = job->n_segments;
    rec = (const job_record_t *)(const void *)(job + 1); /* the first segment */
    if (job->source == JOB_SOURCE_TABLE) {
        /* out table after the job: walk the segments to find its end */
        const uint8_t *p = (const uint8_t *)(job + 1);
        uint32_t i, n_total = 0u;
        for (i = 0u; i < job->n_segments; ++i) {
            const job_segment_t *sg = (const job_segment_t *)(const void *)p;
            n_total += sg->n_records;
            p += sizeof *sg + sg->n_records * sizeof(job_record_t);
        }
        out_hdr = (out_header_t *)(((uintptr_t)p + 15u) & ~(uintptr_t)15u);
        out_rec = (out_record_t *)(out_hdr + 1);
        out_cap = (uint32_t)((JOB_END - (uintptr_t)out_rec) / sizeof *out_rec);
        out_hdr->n_records = 0u;
        if (out_cap < n_total) {
            board_failsafe(BOARD_BAD_JOB);
            finish(2u);
        }
        out_hdr->n_records = 0u;
        out_hdr->status = BOARD_OK;
        out_hdr->status_at = 0u;
    } else {
        job_record_t none;
        rec_left = 0u;
        seg_left = 1u;
        {
            /* parameters only: next_table() initialises the core from the segment */
            const job_segment_t *sg = (const job_segment_t *)(const void *)rec;
            if (sg->n_records != 0u) {
                board_failsafe(BOARD_BAD_JOB);
                finish(2u);
            }
        }
        (void)next_table(&none); /* initialises the trigger from the segment */
        UART0_BAUDDIV = 16u;
        UART0_CTRL = 1u | 2u | 8u; /* TX, RX, RX interrupt */
        NVIC_IPR_BYTE(UART0_RX_IRQ) = 0x80u;
        NVIC_ISER0 = 1u << UART0_RX_IRQ;
        uart_frame4('R', (uint8_t)JOB_VERSION);
    }
    /* watchdog: NMI on the first expiry, reset on the second */
    WDOG_LOCK = WDOG_UNLOCK_KEY;
    WDOG_LOAD = job->wdog_load;
    WDOG_CTRL = 3u;
    WDOG_LOCK = 0u;
    /* sample timer, highest priority */
    NVIC_IPR_BYTE(TIMER0_IRQ) = 0x00u;
    TIMER0_RELOAD = job->timer_reload;
    TIMER0_INTSTATUS = 1u;
    NVIC_ISER0 = 1u << TIMER0_IRQ;
    TIMER0_CTRL = 1u | 8u;
    while (!done) {
        if (reply_full != 0u) {
            uint32_t copy[6];
            uint32_t i;
            __asm__ volatile("cpsid i" ::: "memory"); /* consistent copy of the slot */
            for (i = 0u; i < 6u; ++i) {
                copy[i] = reply[i];
            }
            reply_full = 0u;
            __asm__ volatile("cpsie i" ::: "memory");
            for (i = 0u; i < 6u; ++i) {
                uart_put32(copy[i]);
            }
        } else if (job->source == JOB_SOURCE_UART) {
            __asm__ volatile("wfi"); /* woken by the next tick or UART byte */
        }
        /* TABLE: no WFI, the loop polls. Under QEMU's -icount a sleeping core turns every
         * tick into a clock warp through QEMU's main loop (3 times slower to emulate);
         * with the UART source the WFI lets that loop deliver the bytes sooner. */
    }
    finish(board_status == BOARD_OK ? 0u : 3u);
    for (;;) {
        __asm__ volatile("wfi");
    }
}
