/*
 * main.c - run the trigger over a recorded sample stream file, on the target under QEMU
 * (semihosting file I/O) or on a host (any hosted C99 libc).
 *
 *   usage: trigger.elf STREAM DETECTOR THRESHOLD_BITS DEBOUNCE DELAY MAX_GAP STUCK
 *
 *   STREAM          stream file (format below), path relative to QEMU's working directory
 *   DETECTOR        0 = wave_force, 1 = tip_acceleration
 *   THRESHOLD_BITS  the float32 threshold as its IEEE bit pattern (decimal or 0x hex):
 *                   no float parsing on the target, and no rounding ambiguity
 *   DEBOUNCE DELAY MAX_GAP STUCK   the integer trigger parameters
 *
 * Stream file (psmeid_ros/trigger/firmware.py writes it), all little-endian, no padding:
 *   offset 0   4 bytes  magic "PSST"
 *   offset 4   uint16   format version, 1
 *   offset 6   uint16   value size: 4 (float32) or 8 (float64)
 *   offset 8   uint64   number of records N
 *   offset 16  N records of { uint64 tick; float32 or float64 value }  (12 or 16 bytes)
 * float64 values are rounded to float32 by a C cast (round to nearest even) before
 * trigger_step(), exactly what the Python core's struct-based rounding does.
 *
 * Output on stdout, one line per event (after a sample whose step released, or changed the
 * state or the fault bits), then one summary line:
 *   event i=<record index> k=<tick> action=<NONE|RELEASE> state=<NAME> faults=<bits>
 *         count=<debounce count> k_det=<detection tick>          (one line)
 *   summary samples=<N> duplicates=<n> state=<NAME> faults=<bits> k_det=<k> k_release=<k>
 * Exit status: 0 done, 1 stream file unreadable or malformed, 2 bad arguments/parameters.
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "../trigger.h"

#define CHUNK_RECORDS 64u

static const char *const STATE_NAMES[4] = {"ARMED", "DETECTED", "RELEASED", "FAULT"};

/* Line assembly without printf (newlib-nano's printf has no 64-bit integers). */
static char line[256];
static size_t line_len;

static void put_str(const char *s)
{
    while (*s != '\0' && line_len + 1u < sizeof line) {
        line[line_len++] = *s++;
    }
}

static void put_u64(uint64_t v)
{
    char digits[21];
    size_t n = 0u;
    do {
        digits[n++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v != 0u);
    while (n > 0u && line_len + 1u < sizeof line) {
        line[line_len++] = digits[--n];
    }
}

static void put_field(const char *name, uint64_t v)
{
    put_str(" ");
    put_str(name);
    put_str("=");
    put_u64(v);
}

static void end_line(void)
{
    line[line_len++] = '\n';
    line[line_len] = '\0';
    fputs(line, stdout);
    line_len = 0u;
}

static int parse_u32(const char *s, uint32_t *out)
{
    uint64_t v = 0u;
    uint32_t base = 10u;
    if (s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) {
        base = 16u;
        s += 2;
    }
    if (*s == '\0') {
        return -1;
    }
    for (; *s != '\0'; ++s) {
        uint32_t d;
        if (*s >= '0' && *s <= '9') {
            d = (uint32_t)(*s - '0');
        } else if (base == 16u && *s >= 'a' && *s <= 'f') {
            d = (uint32_t)(*s - 'a' + 10);
        } else if (base == 16u && *s >= 'A' && *s <= 'F') {
            d = (uint32_t)(*s - 'A' + 10);
        } else {
            return -1;
        }
        if (d >= base) {
            return -1;
        }
        v = v * base + d;
        if (v > 0xffffffffu) {
            return -1;
        }
    }
    *out = (uint32_t)v;
    return 0;
}

static uint64_t le_u64(const unsigned char *b)
{
    uint64_t v = 0u;
    int i;
    for (i = 7; i >= 0; --i) {
        v = (v << 8) | b[i];
    }
    return v;
}

static float le_value(const unsigned char *b, unsigned size)
{
    if (size == 4u) {
        uint32_t u = (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16
                     | (uint32_t)b[3] << 24;
        float f;
        memcpy(&f, &u, sizeof f);
        return f;
    } else {
        uint64_t u = le_u64(b);
        double d;
        memcpy(&d, &u, sizeof d);
        return (float)d;
    }
}

static void print_event(uint64_t i, uint64_t k, int action, const trigger_state_t *s)
{
    put_str("event");
    put_field("i", i);
    put_field("k", k);
    put_str(action == TRIGGER_ACTION_RELEASE ? " action=RELEASE" : " action=NONE");
    put_str(" state=");
    put_str(STATE_NAMES[s->state & 3u]);
    put_field("faults", s->faults);
    put_field("count", s->count);
    put_field("k_det", s->k_det);
    end_line();
}

int main(int argc, char **argv)
{
    static unsigned char buf[CHUNK_RECORDS * 16u];
    trigger_params_t p;
    trigger_state_t s;
    uint32_t thr_bits;
    unsigned char header[16];
    unsigned value_size, rec_size;
    uint64_t n, i;
    FILE *f;

    if (argc != 8 || parse_u32(argv[2], &p.detector) != 0 || parse_u32(argv[3], &thr_bits) != 0
        || parse_u32(argv[4], &p.debounce) != 0 || parse_u32(argv[5], &p.delay_samples) != 0
        || parse_u32(argv[6], &p.max_gap) != 0 || parse_u32(argv[7], &p.stuck_samples) != 0) {
        fputs("usage: trigger.elf STREAM DETECTOR THRESHOLD_BITS DEBOUNCE DELAY MAX_GAP STUCK\n",
              stderr);
        return 2;
    }
    memcpy(&p.threshold, &thr_bits, sizeof p.threshold);
    if (trigger_init(&s, &p) != TRIGGER_OK) {
        fputs("trigger: invalid parameters\n", stderr);
        return 2;
    }
    f = fopen(argv[1], "rb");
    if (f == NULL) {
        fputs("trigger: cannot open the stream file\n", stderr);
        return 1;
    }
    if (fread(header, 1u, sizeof header, f) != sizeof header || memcmp(header, "PSST", 4u) != 0
        || header[4] != 1u || header[5] != 0u || (header[6] != 4u && header[6] != 8u)
        || header[7] != 0u) {
        fputs("trigger: not a version-1 PSST stream file\n", stderr);
        fclose(f);
        return 1;
    }
    value_size = header[6];
    rec_size = 8u + value_size;
    n = le_u64(header + 8);

    for (i = 0u; i < n;) {
        uint64_t want = n - i < CHUNK_RECORDS ? n - i : CHUNK_RECORDS;
        size_t got = fread(buf, rec_size, (size_t)want, f);
        size_t j;
        if (got != (size_t)want) {
            fputs("trigger: stream file shorter than its record count\n", stderr);
            fclose(f);
            return 1;
        }
        for (j = 0u; j < got; ++j, ++i) {
            const unsigned char *r = buf + j * rec_size;
            const uint64_t k = le_u64(r);
            const uint32_t state0 = s.state;
            const uint32_t faults0 = s.faults;
            const int action = trigger_step(&s, k, le_value(r + 8, value_size));
            if (action != TRIGGER_ACTION_NONE || s.state != state0 || s.faults != faults0) {
                print_event(i, k, action, &s);
            }
        }
    }
    fclose(f);

    put_str("summary");
    put_field("samples", n);
    put_field("duplicates", s.duplicates);
    put_str(" state=");
    put_str(STATE_NAMES[s.state & 3u]);
    put_field("faults", s.faults);
    put_field("k_det", s.k_det);
    put_field("k_release", s.k_release);
    end_line();
    fflush(stdout);
    return 0;
}
