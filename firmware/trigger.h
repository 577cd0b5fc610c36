/*
 * trigger.h - the PSMEID slam trigger as firmware: C99, no heap, fixed-size state.
 *
 * A line-for-line port of psmeid_ros/trigger/core.py (TriggerCore, TriggerParams). The two
 * must take the same decision on every sample: the tests in tests/firmware run both side by
 * side (host gcc build through ctypes, and a Cortex-M3 build under qemu-system-arm) and any
 * difference in state, fault bits, detection or release tick is a failure.
 *
 * Per plant sample k (an unsigned 32-bit tick; time = k * sample period) the core gets the
 * detector input x and decides:
 *
 *   ARMED    --(x, or |x| for tip_acceleration, > threshold for `debounce`
 *               consecutive samples)--> DETECTED at k_det
 *   DETECTED --(k - k_det >= delay_samples)--> RELEASED: TRIGGER_ACTION_RELEASE once, at k
 *   any      --(non-finite x, gap > max_gap, tick backwards or repeated with another value)
 *               --> FAULT (also from RELEASED: the release was sent, the link fault is
 *               still reported)
 *   ARMED, DETECTED before its due tick --(x bit-identical and nonzero for stuck_samples
 *               samples)--> FAULT. On the due tick the release depends on time only, so a
 *               plateau (a saturated sensor at the slam peak) does not veto it.
 *   RELEASED, FAULT: no further detection or release until trigger_reset().
 *
 * A sample repeating the last tick with the same value (same float32 bits) is a duplicate and
 * ignored (counted in `duplicates`). Up to `max_gap` missing ticks are tolerated: the delay
 * counts ticks, not samples, so the release is sent at the first sample at or after it is due.
 *
 * Ticks are 32 bits wide and compared modulo 2^32 (serial-number arithmetic): d = k - k_last
 * (mod 2^32) is a new sample for 1 <= d < 2^31, a repeat for d = 0, backwards for d >= 2^31.
 * So a board may feed a free-running 32-bit hardware tick (it wraps after 11.9 h at 100 kHz)
 * and nothing happens at the wrap. A caller with 64-bit ticks passes the low 32 bits; the
 * Python core compares the same way, so both agree on every stream.
 *
 * Detector arithmetic: IEEE-754 binary32 ("float32") values, compared exactly as integers:
 *   - The Python core rounds each input with struct.pack('<f') - the same round-to-nearest-
 *     even conversion C does in (float)x - so host, target and Python see bit-identical values.
 *   - The threshold is a positive *normal* float32 (trigger_init rejects subnormals). For a
 *     finite v and such a threshold T, v > T exactly when the bits of v, read as a signed
 *     int32, exceed T's bits (negative v and -0 are negative int32s; non-negative floats are
 *     ordered like their bit patterns), and |v| > T when the bits with the sign cleared
 *     exceed T's bits. One integer compare: no soft-float call on an M3, no FPU flag (flush-
 *     to-zero, default-NaN) that could change a result on an M4F, immune to -ffast-math.
 *     Subnormal inputs are compared exactly too.
 *   - NaN/inf/zero tests and |x| use the bit pattern (exponent all ones = non-finite).
 *   - NaN: every NaN counts as the same value for duplicate/stuck detection (its bits are
 *     taken as TRIGGER_NAN_BITS), because a double->float conversion may or may not keep the
 *     NaN's sign and payload (x86 SSE keeps them, gcc's ARM soft-float returns 0x7fc00000).
 *   Build without -ffast-math anyway; the Makefile also sets -ffp-contract=off.
 *
 * Counters are uint32_t: duplicates saturates at UINT32_MAX; same counts modulo 2^32 (it is
 * only compared with stuck_samples <= 1e6, reached long before a wrap); count stops at debounce.
 *
 * Integration (ISR use): trigger_step() is not reentrant per state; call it from one context
 * (the sample interrupt). Another context (a background loop, a telemetry task) may read
 * `state`, `faults` and `k_release` (single aligned 32-bit words, each read atomic on a
 * Cortex-M); anything needing several fields consistent (count with k_det, value with
 * last_bits) must be copied with the sample interrupt masked (a critical section).
 *
 * Numbers (states, fault bits) are those of psmeid_msgs/msg/TriggerStatus.msg and core.py.
 */
#ifndef PSMEID_TRIGGER_H
#define PSMEID_TRIGGER_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* States. */
#define TRIGGER_ARMED 0u
#define TRIGGER_DETECTED 1u
#define TRIGGER_RELEASED 2u
#define TRIGGER_FAULT 3u

/* Fault bits (a bitmask, accumulated until trigger_reset()). */
#define TRIGGER_FAULT_NAN 1u             /* a non-finite input value */
#define TRIGGER_FAULT_MISSING 2u         /* more than max_gap ticks missing */
#define TRIGGER_FAULT_CLOCK_BACKWARDS 4u /* tick smaller, or repeated with another value */
#define TRIGGER_FAULT_STUCK 8u           /* input frozen (bit-identical, nonzero) */

/* What trigger_step() asks the caller to do. */
#define TRIGGER_ACTION_NONE 0
#define TRIGGER_ACTION_RELEASE 1

/* Detector signals (TriggerParams.detector_signal). */
#define TRIGGER_WAVE_FORCE 0u       /* signed wave contact compression, N: x > threshold */
#define TRIGGER_TIP_ACCELERATION 1u /* hull tip acceleration, m/s^2: |x| > threshold */

/* Bits every NaN input is recorded as (the canonical quiet NaN). */
#define TRIGGER_NAN_BITS 0x7fc00000u

/* Parameter limits (as TriggerParams validates them). */
#define TRIGGER_THRESHOLD_MAX_BITS 0x4e6e6b28u /* 1e9f */
#define TRIGGER_THRESHOLD_MIN_BITS 0x00800000u /* FLT_MIN: the smallest normal float32 */
#define TRIGGER_INT_PARAM_MAX 1000000u

/* trigger_init() results. */
#define TRIGGER_OK 0
#define TRIGGER_EPARAM (-1)

/* Configuration: TriggerParams. */
typedef struct {
    uint32_t detector;      /* TRIGGER_WAVE_FORCE or TRIGGER_TIP_ACCELERATION */
    float threshold;        /* detector level, signal unit, a normal float32 in [FLT_MIN, 1e9] */
    uint32_t debounce;      /* consecutive samples above threshold to detect, >= 1 */
    uint32_t delay_samples; /* ticks from detection to release */
    uint32_t max_gap;       /* missing ticks tolerated between two received samples */
    uint32_t stuck_samples; /* repeats of a nonzero value that are a fault; 0 disables */
} trigger_params_t;

/* State: TriggerCore's attributes, same names (ticks: the low 32 bits). Fixed size, no
 * pointers. */
typedef struct {
    trigger_params_t p;
    uint32_t thr_bits;   /* the threshold's float32 bits (set by trigger_init) */
    uint32_t level_mask; /* 0x7fffffff for |x| (tip_acceleration), else all ones */
    uint32_t gap_limit;  /* max_gap + 1: the largest tick step accepted */
    uint32_t k_last;     /* last tick accepted */
    uint32_t last_bits;  /* last input as float32 bits (NaN as TRIGGER_NAN_BITS) */
    uint32_t same;       /* consecutive repeats of last_bits (nonzero values only), mod 2^32 */
    float value;         /* last input, float32 */
    uint32_t state;      /* TRIGGER_ARMED ... TRIGGER_FAULT */
    uint32_t count;      /* debounce counter (never above debounce) */
    uint32_t seen;       /* 0 before the first sample */
    uint32_t faults;     /* TRIGGER_FAULT_* bits seen so far */
    uint32_t k_det;      /* detection tick */
    uint32_t k_release;  /* tick of the release */
    uint32_t duplicates; /* duplicate samples ignored, saturating */
} trigger_state_t;

/* Check `p`, copy it into `s` and reset. TRIGGER_EPARAM (s untouched) if `p` is invalid. */
int trigger_init(trigger_state_t *s, const trigger_params_t *p);

/* Back to ARMED with no history (parameters kept). */
void trigger_reset(trigger_state_t *s);

/* Process the sample at tick k with detector input x (N or m/s^2); returns TRIGGER_ACTION_*.
 * TRIGGER_ACTION_RELEASE comes exactly once per run, on the tick the release is due. */
int trigger_step(trigger_state_t *s, uint32_t k, float x);

/* Ticks left before the release while DETECTED, 0 otherwise. */
uint32_t trigger_delay_remaining(const trigger_state_t *s);

#ifdef __cplusplus
}
#endif

#endif /* PSMEID_TRIGGER_H */
