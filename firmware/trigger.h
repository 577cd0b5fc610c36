/*
 * trigger.h - the PSMEID slam trigger as firmware: C99, no heap, fixed-size state.
 *
 * A line-for-line port of psmeid_ros/trigger/core.py (TriggerCore, TriggerParams). The two
 * must take the same decision on every sample: the tests in tests/firmware run both side by
 * side (host gcc build through ctypes, and a Cortex-M3 build under qemu-system-arm) and any
 * difference in state, fault bits, detection or release tick is a failure.
 *
 * Per plant sample k (an unsigned tick count; time = k * sample period) the core gets the
 * detector input x and decides:
 *
 *   ARMED    --(x, or |x| for tip_acceleration, > threshold for `debounce`
 *               consecutive samples)--> DETECTED at k_det
 *   DETECTED --(k - k_det >= delay_samples)--> RELEASED: TRIGGER_ACTION_RELEASE once, at k
 *   any      --(non-finite x, gap > max_gap, tick backwards or repeated with another value,
 *               x bit-identical and nonzero for stuck_samples samples)--> FAULT
 *   RELEASED, FAULT: no further detection or release until trigger_reset(). The tick checks
 *               (backwards, gap) still run in these states and can still set fault bits
 *               (and move RELEASED to FAULT), exactly as the Python core does.
 *
 * A sample repeating the last tick with the same value (same float32 bits) is a duplicate and
 * ignored (counted in `duplicates`). Up to `max_gap` missing ticks are tolerated: the delay
 * counts ticks, not samples, so the release is sent at the first sample at or after it is due.
 *
 * Detector arithmetic: IEEE-754 binary32 ("float32"), not fixed point. Why:
 *   - The target class is a Cortex-M4F, whose FPU is single precision only: every operation
 *     the detector needs (|x|, compare with the threshold, finiteness) is one instruction.
 *     On a Cortex-M3 (no FPU, mps2-an385 in the tests) the same code links gcc's soft-float
 *     compare routines, which are exact IEEE too.
 *   - The Python core rounds each input with struct.pack('<f') - the same round-to-nearest-
 *     even conversion C does in (float)x - and compares float32 values, so host, target and
 *     Python see bit-identical values and identical comparisons. There is no arithmetic on
 *     floats at all (the input is rounded once by the caller, then only compared), so no
 *     rounding, contraction (FMA) or evaluation-order difference can creep in.
 *   - Fixed point would need a scale and a word size chosen per signal (N vs m/s^2, 65 N vs
 *     150 m/s^2 peaks) and a saturation rule; each is a choice to get wrong and to keep in
 *     step with the Python core. float32 has none: 24-bit precision over any range.
 *   - The one float operation is `level > threshold`. NaN/inf/zero tests and |x| use the
 *     IEEE bit pattern (exponent all ones = non-finite; sign bit cleared = |x|): exact, no
 *     soft-float calls on an M3, and immune to -ffast-math.
 *   - NaN: every NaN counts as the same value for duplicate/stuck detection (its bits are
 *     taken as TRIGGER_NAN_BITS), because a double->float conversion may or may not keep the
 *     NaN's sign and payload (x86 SSE keeps them, gcc's ARM soft-float returns 0x7fc00000).
 *   Build without -ffast-math anyway; the Makefile also sets -ffp-contract=off.
 *
 * Ticks are uint64_t; counters saturate (debounce count at UINT32_MAX) or are uint64_t and
 * cannot wrap in any physical run (2^64 samples at 100 kHz is ~5.8 million years).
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
#define TRIGGER_THRESHOLD_MAX 1e9f
#define TRIGGER_INT_PARAM_MAX 1000000u

/* trigger_init() results. */
#define TRIGGER_OK 0
#define TRIGGER_EPARAM (-1)

/* Configuration: TriggerParams. */
typedef struct {
    uint32_t detector;      /* TRIGGER_WAVE_FORCE or TRIGGER_TIP_ACCELERATION */
    float threshold;        /* detector level, signal unit, in (0, 1e9] */
    uint32_t debounce;      /* consecutive samples above threshold to detect, >= 1 */
    uint32_t delay_samples; /* ticks from detection to release */
    uint32_t max_gap;       /* missing ticks tolerated between two received samples */
    uint32_t stuck_samples; /* repeats of a nonzero value that are a fault; 0 disables */
} trigger_params_t;

/* State: TriggerCore's attributes, same names. Fixed size, no pointers. */
typedef struct {
    trigger_params_t p;
    uint64_t k_det;      /* detection tick */
    uint64_t k_last;     /* last tick accepted */
    uint64_t k_release;  /* tick of the release */
    uint64_t same;       /* consecutive repeats of last_bits (nonzero values only) */
    uint64_t duplicates; /* duplicate samples ignored */
    uint32_t state;      /* TRIGGER_ARMED ... TRIGGER_FAULT */
    uint32_t faults;     /* TRIGGER_FAULT_* bits seen so far */
    uint32_t count;      /* debounce counter, saturating */
    uint32_t seen;       /* 0 before the first sample */
    uint32_t last_bits;  /* last input as float32 bits (NaN as TRIGGER_NAN_BITS) */
    float value;         /* last input, float32 */
} trigger_state_t;

/* Check `p`, copy it into `s` and reset. TRIGGER_EPARAM (s untouched) if `p` is invalid. */
int trigger_init(trigger_state_t *s, const trigger_params_t *p);

/* Back to ARMED with no history (parameters kept). */
void trigger_reset(trigger_state_t *s);

/* Process the sample at tick k with detector input x (N or m/s^2); returns TRIGGER_ACTION_*.
 * TRIGGER_ACTION_RELEASE comes exactly once per run, on the tick the release is due. */
int trigger_step(trigger_state_t *s, uint64_t k, float x);

/* Ticks left before the release while DETECTED, 0 otherwise. */
uint64_t trigger_delay_remaining(const trigger_state_t *s);

#ifdef __cplusplus
}
#endif

#endif /* PSMEID_TRIGGER_H */
