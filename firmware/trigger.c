/*
 * trigger.c - the PSMEID slam trigger state machine (see trigger.h; port of
 * psmeid_ros/trigger/core.py, statement for statement, in the same order).
 *
 * C99, freestanding: needs only <stdint.h> and <string.h>'s memcpy (which gcc inlines for
 * 4 bytes). No heap, no stdio, no libm, no floating-point arithmetic (values are compared by
 * their bits, see trigger.h).
 */
#include "trigger.h"

#include <string.h>

/* A branch hint (GNU C); plain C99 elsewhere. Keeps the NaN path off the fast path. */
#if defined(__GNUC__)
#define UNLIKELY(c) __builtin_expect(!!(c), 0)
#else
#define UNLIKELY(c) (c)
#endif

/* IEEE-754 binary32 bit pattern of v. */
static uint32_t float_bits(float v)
{
    uint32_t b;
    memcpy(&b, &v, sizeof b);
    return b;
}

static int fault(trigger_state_t *s, uint32_t bit)
{
    s->faults |= bit;
    s->state = TRIGGER_FAULT;
    return TRIGGER_ACTION_NONE;
}

int trigger_init(trigger_state_t *s, const trigger_params_t *p)
{
    const uint32_t thr = float_bits(p->threshold);
    if (p->detector != TRIGGER_WAVE_FORCE && p->detector != TRIGGER_TIP_ACCELERATION) {
        return TRIGGER_EPARAM;
    }
    /* A positive normal float32 up to 1e9 (as bits: sign clear, so NaN, inf, negatives,
     * zero and subnormals all fail). */
    if (thr < TRIGGER_THRESHOLD_MIN_BITS || thr > TRIGGER_THRESHOLD_MAX_BITS) {
        return TRIGGER_EPARAM;
    }
    if (p->debounce < 1u || p->debounce > TRIGGER_INT_PARAM_MAX
        || p->delay_samples > TRIGGER_INT_PARAM_MAX || p->max_gap > TRIGGER_INT_PARAM_MAX
        || p->stuck_samples > TRIGGER_INT_PARAM_MAX) {
        return TRIGGER_EPARAM;
    }
    s->p = *p;
    s->thr_bits = thr;
    s->gap_limit = p->max_gap + 1u;
    s->level_mask = p->detector == TRIGGER_TIP_ACCELERATION ? 0x7fffffffu : 0xffffffffu;
    trigger_reset(s);
    return TRIGGER_OK;
}

void trigger_reset(trigger_state_t *s)
{
    s->state = TRIGGER_ARMED;
    s->faults = 0u;
    s->count = 0u;
    s->k_det = 0u;
    s->k_last = 0u;
    s->k_release = 0u;
    s->seen = 0u;
    s->last_bits = 0u;
    s->same = 0u;
    s->duplicates = 0u;
    s->value = 0.0f;
}

uint32_t trigger_delay_remaining(const trigger_state_t *s)
{
    uint32_t elapsed;
    if (s->state != TRIGGER_DETECTED) {
        return 0u;
    }
    elapsed = s->k_last - s->k_det; /* modulo 2^32 */
    return elapsed >= s->p.delay_samples ? 0u : s->p.delay_samples - elapsed;
}

int trigger_step(trigger_state_t *s, uint32_t k, float x)
{
    /* Classification on the bit pattern: exactly IEEE (NaN: exponent all ones and a
     * nonzero fraction; inf: exponent all ones; zero: +0 or -0). */
    const uint32_t raw = float_bits(x);
    const uint32_t magnitude = raw & 0x7fffffffu;
    uint32_t bits = raw;
    uint32_t same = 0u;

    if (UNLIKELY(magnitude > 0x7f800000u)) {
        bits = TRIGGER_NAN_BITS;
    }
    if (s->seen) {
        const uint32_t d = k - s->k_last; /* modulo 2^32 */
        if (d == 0u && bits == s->last_bits) {
            s->duplicates += (s->duplicates != UINT32_MAX);
            return TRIGGER_ACTION_NONE;
        }
        if (d == 0u || d >= 0x80000000u) {
            return fault(s, TRIGGER_FAULT_CLOCK_BACKWARDS);
        }
        if (d > s->gap_limit) { /* d - 1 > max_gap */
            s->k_last = k;
            return fault(s, TRIGGER_FAULT_MISSING);
        }
        if (bits == s->last_bits && magnitude != 0u) {
            same = s->same + 1u; /* modulo 2^32 (trigger.h) */
        }
    } else {
        s->seen = 1u;
    }
    s->k_last = k;
    s->last_bits = bits;
    s->same = same;
    s->value = x;
    /* Non-finite: NaN or +-inf (exponent field all ones). Reported in every state. */
    if (magnitude >= 0x7f800000u) {
        return fault(s, TRIGGER_FAULT_NAN);
    }
    if (s->state >= TRIGGER_RELEASED) {
        return TRIGGER_ACTION_NONE;
    }
    if (s->state == TRIGGER_DETECTED && k - s->k_det >= s->p.delay_samples) {
        s->state = TRIGGER_RELEASED;
        s->k_release = k;
        return TRIGGER_ACTION_RELEASE;
    }
    if (s->p.stuck_samples != 0u && same >= s->p.stuck_samples) {
        return fault(s, TRIGGER_FAULT_STUCK);
    }
    if (s->state == TRIGGER_ARMED) {
        /* The float32 detector comparison, exact on the bits (trigger.h); level_mask
         * clears the sign bit for |x| (tip_acceleration). */
        if ((int32_t)(raw & s->level_mask) > (int32_t)s->thr_bits) {
            /* count <= debounce <= TRIGGER_INT_PARAM_MAX: it cannot wrap */
            if (++s->count >= s->p.debounce) {
                s->state = TRIGGER_DETECTED;
                s->k_det = k;
                if (s->p.delay_samples == 0u) {
                    s->state = TRIGGER_RELEASED;
                    s->k_release = k;
                    return TRIGGER_ACTION_RELEASE;
                }
            }
        } else {
            s->count = 0u;
        }
    }
    return TRIGGER_ACTION_NONE;
}
