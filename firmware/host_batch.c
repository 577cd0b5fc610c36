/*
 * host_batch.c - consecutive samples through trigger_step() in one call (host build only,
 * not part of the firmware image). The trigger node's c99 backend steps a whole
 * PlantSampleBatch per call instead of one ctypes call per sample; each sample goes through
 * trigger_step() exactly as a call from Python would, so the decisions are the same.
 */
#include "trigger.h"

/* Step ticks k0, k0 + 1, ... (modulo 2^32) with inputs x[0], x[1], ..., each converted as
 * (float)x[i] (what ctypes does with a c_float argument), until n samples are done or a step
 * changed the state or asked for an action. Returns how many samples were stepped (0 only
 * for n == 0); the last one's action is written to *action. */
uint32_t trigger_step_run(trigger_state_t *s, uint32_t k0, const double *x, uint32_t n,
                          int *action);

uint32_t trigger_step_run(trigger_state_t *s, uint32_t k0, const double *x, uint32_t n,
                          int *action)
{
    uint32_t i;
    for (i = 0u; i < n; ++i) {
        const uint32_t before = s->state;
        const int a = trigger_step(s, k0 + i, (float)x[i]);
        if (a != TRIGGER_ACTION_NONE || s->state != before) {
            *action = a;
            return i + 1u;
        }
    }
    *action = TRIGGER_ACTION_NONE;
    return n;
}
