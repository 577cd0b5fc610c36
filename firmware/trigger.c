/*
 * trigger.c - the PSMEID slam trigger state machine (see trigger.h; port of
 * psmeid_ros/trigger/core.py, statement for statement, in the same order).
 *
 * C99, freestanding-friendly: needs only <stdint.h> and <string.h>'s memcpy (which gcc
 * inlines for 4 bytes). No heap, no stdio, no libm.
 */
#include "trigger.h"

#include <string.h>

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
    if (p->detector != TRIGGER_WAVE_FORCE && p->detector != TRIGGER_TIP_ACCELERATION) {
        return TRIGGER_EPARAM;
    }
    /* Written so that NaN fails too. */
    if (!(p->threshold > 0.0f && p->threshold <= TRIGGER_THRESHOLD_MAX)) {
        return TRIGGER_EPARAM;
    }
    if (p->debounce < 1u || p->debounce > TRIGGER_INT_PARAM_MAX
        || p->delay_samples > TRIGGER_INT_PARAM_MAX || p->max_gap > TRIGGER_INT_PARAM_MAX
        || p->stuck_samples > TRIGGER_INT_PARAM_MAX) {
        return TRIGGER_EPARAM;
    }
    s->p = *p;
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

uint64_t trigger_delay_remaining(const trigger_state_t *s)
{
    uint64_t elapsed;
    if (s->state != TRIGGER_DETECTED) {
        return 0u;
    }
    elapsed = s->k_last - s->k_det;
    return elapsed >= s->p.delay_samples ? 0u : (uint64_t)s->p.delay_samples - elapsed;
}

int trigger_step(trigger_state_t *s, uint64_t k, float x)
{
    /* Classification on the bit pattern: exactly IEEE (NaN: exponent all ones and a
     * nonzero fraction; inf: exponent all ones; zero: +0 or -0), integer-only on an M3,
     * and immune to -ffast-math. Only the threshold comparison is float arithmetic. */
    const float v = x;
    const uint32_t raw = float_bits(v);
    const uint32_t magnitude = raw & 0x7fffffffu;
    const int is_nan = magnitude > 0x7f800000u;
    const uint32_t bits = is_nan ? TRIGGER_NAN_BITS : raw;
    uint64_t same;

    if (s->seen) {
        if (k == s->k_last && bits == s->last_bits) {
            s->duplicates++;
            return TRIGGER_ACTION_NONE;
        }
        if (k <= s->k_last) {
            return fault(s, TRIGGER_FAULT_CLOCK_BACKWARDS);
        }
        /* k > k_last here, so k - k_last - 1 cannot wrap. */
        if (k - s->k_last - 1u > (uint64_t)s->p.max_gap) {
            s->k_last = k;
            return fault(s, TRIGGER_FAULT_MISSING);
        }
    }
    same = (s->seen && bits == s->last_bits && magnitude != 0u) ? s->same + 1u : 0u;
    s->seen = 1u;
    s->k_last = k;
    s->last_bits = bits;
    s->same = same;
    s->value = v;
    if (s->state >= TRIGGER_RELEASED) {
        return TRIGGER_ACTION_NONE;
    }
    /* Non-finite: NaN or +-inf (exponent field all ones). */
    if (magnitude >= 0x7f800000u) {
        return fault(s, TRIGGER_FAULT_NAN);
    }
    if (s->p.stuck_samples != 0u && same >= (uint64_t)s->p.stuck_samples) {
        return fault(s, TRIGGER_FAULT_STUCK);
    }
    if (s->state == TRIGGER_ARMED) {
        float level = v;
        if (s->p.detector == TRIGGER_TIP_ACCELERATION) {
            memcpy(&level, &magnitude, sizeof level); /* |v|: sign bit cleared */
        }
        if (level > s->p.threshold) { /* the float32 detector comparison */
            if (s->count != UINT32_MAX) {
                s->count++;
            }
            if (s->count >= s->p.debounce) {
                s->state = TRIGGER_DETECTED;
                s->k_det = k;
            }
        } else {
            s->count = 0u;
        }
    }
    if (s->state == TRIGGER_DETECTED && k - s->k_det >= (uint64_t)s->p.delay_samples) {
        s->state = TRIGGER_RELEASED;
        s->k_release = k;
        return TRIGGER_ACTION_RELEASE;
    }
    return TRIGGER_ACTION_NONE;
}
