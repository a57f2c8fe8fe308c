/* The shared test vectors from the C side: exact encoder bytes, and the signal chain against the
 * scipy/numpy reference (tools/reference.py) to float32 precision, with the solver-written calConsts. */
#include <float.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "fw/frame.h"
#include "fw/unit.h"

#define CUTOFF_HZ 5.0f /* as tools/make_vectors.py */
#define MAX_ROWS 1024
#define LINE 16384

static FILE *open_vector(const char *name)
{
    char path[512];
    snprintf(path, sizeof path, "%s/%s", FW_VECTORS_DIR, name);
    FILE *f = fopen(path, "rb");
    if (!f)
        fail_msg("cannot open %s", path);
    return f;
}

/* Checks a header line: optional first column, then the layout's field names in order. */
static void check_header(FILE *f, const fw_layout_t *l, const char *first)
{
    static char line[LINE];
    assert_non_null(fgets(line, sizeof line, f));
    line[strcspn(line, "\r\n")] = '\0';
    char *save = NULL, *tok = strtok_r(line, ",", &save);
    if (first) {
        assert_string_equal(tok, first);
        tok = strtok_r(NULL, ",", &save);
    }
    for (unsigned i = 0; i < l->field_count; i++, tok = strtok_r(NULL, ",", &save)) {
        assert_non_null(tok);
        assert_string_equal(tok, l->fields[i].name);
    }
    assert_null(tok);
}

static void encoder_vector(const char *name)
{
    const fw_layout_t *l = fw_layout_find(name);
    assert_non_null(l);
    char file[64];
    snprintf(file, sizeof file, "encoder_%s.csv", name);
    FILE *csv = open_vector(file);
    snprintf(file, sizeof file, "encoder_%s.bin", name);
    FILE *bin = open_vector(file);
    check_header(csv, l, "counter");
    static char line[LINE];
    unsigned rows = 0;
    while (fgets(line, sizeof line, csv)) {
        char *p = line, *end;
        uint32_t counter = (uint32_t)strtoul(p, &end, 10);
        float values[FW_MAX_FIELDS];
        for (unsigned i = 0; i < l->field_count; i++) {
            assert_int_equal(*end, ',');
            p = end + 1;
            uint32_t bits = (uint32_t)strtoul(p, &end, 16);
            memcpy(&values[i], &bits, sizeof bits);
        }
        uint8_t mine[FW_MAX_FRAME], expected[FW_MAX_FRAME];
        size_t n = fw_frame_encode(mine, sizeof mine, l->frame_id, l->frame_id_len, counter, values, l->field_count);
        assert_int_equal(n, l->frame_length);
        if (l->crc) {
            /* The C CRC over the C encoder's bytes equals the CRC make_vectors.py computed (binascii). */
            memset(mine + n - 4, 0, 4);
            assert_int_equal(fw_frame_seal(mine, n, l->frame_id_len), 0);
        }
        assert_int_equal(fread(expected, 1, n, bin), n);
        assert_memory_equal(mine, expected, n);
        rows++;
    }
    assert_true(rows >= 5);
    assert_int_equal(fgetc(bin), EOF); /* every expected frame was produced */
    fclose(csv);
    fclose(bin);
}

static void test_encoder_bytes_scc4(void **state)
{
    (void)state;
    encoder_vector("scc4");
}

static void test_encoder_bytes_six_dof(void **state)
{
    (void)state;
    encoder_vector("six_dof");
}

static void test_encoder_bytes_scc4_crc(void **state)
{
    (void)state;
    encoder_vector("scc4_crc");
}

/* Rows of floats after a header of the layout's field names. */
static unsigned read_table(const char *name, const fw_layout_t *l, float (*rows)[FW_MAX_FIELDS])
{
    FILE *f = open_vector(name);
    check_header(f, l, NULL);
    static char line[LINE];
    unsigned n = 0;
    while (n < MAX_ROWS && fgets(line, sizeof line, f)) {
        char *p = line, *end;
        for (unsigned i = 0; i < l->field_count; i++, p = end + 1) {
            rows[n][i] = strtof(p, &end);
            assert_true(end != p);
        }
        n++;
    }
    fclose(f);
    return n;
}

typedef struct {
    float frames[MAX_ROWS][FW_MAX_FIELDS];
    unsigned count;
    const fw_layout_t *layout;
} capture_t;

static void capture(void *user, const uint8_t *bytes, size_t len)
{
    capture_t *c = user;
    size_t off = FW_SYNC_LEN + c->layout->frame_id_len;
    assert_int_equal(len, c->layout->frame_length);
    assert_float_equal(fw_get_f32le(bytes + off), (float)c->count, 0.0f);
    for (unsigned i = 0; i < c->layout->field_count; i++)
        c->frames[c->count][i] = fw_get_f32le(bytes + off + 4 + 4 * i);
    c->count++;
}

static float samples[MAX_ROWS][FW_MAX_FIELDS], expected[MAX_ROWS][FW_MAX_FIELDS];
static capture_t got;

static void pipeline_vector(fw_comp_mode_t mode, const char *expected_file)
{
    const fw_layout_t *l = fw_layout_find("scc4");
    unsigned ticks = read_table("pipeline_scc4_samples.csv", l, samples);
    unsigned frames = read_table(expected_file, l, expected);
    assert_int_equal(frames, ticks / 10);
    memset(&got, 0, sizeof got);
    got.layout = l;
    static fw_unit_t unit;
    fw_config_t cfg = {l, FW_TICK_HZ, CUTOFF_HZ, mode, cal_triads, CAL_TRIAD_COUNT, capture, &got};
    assert_int_equal(fw_unit_init(&unit, &cfg), FW_UNIT_OK);
    assert_int_equal(unit.comp.matched, l->triad_count); /* the solver-written pair fits */
    for (unsigned t = 0; t < ticks; t++)
        fw_unit_process(&unit, samples[t], 0);
    assert_int_equal(got.count, frames);
    /* Float32 precision: a few units in the last place of the channel's magnitude. */
    double worst = 0.0;
    for (unsigned i = 0; i < l->field_count; i++) {
        double scale = 0.0;
        for (unsigned t = 0; t < ticks; t++)
            scale = fmax(scale, fabs((double)samples[t][i]));
        for (unsigned k = 0; k < frames; k++)
            scale = fmax(scale, fabs((double)expected[k][i]));
        double ulp = scale > 0.0 ? (double)FLT_EPSILON * scale : (double)FLT_MIN;
        for (unsigned k = 0; k < frames; k++) {
            double err = fabs((double)got.frames[k][i] - (double)expected[k][i]) / ulp;
            if (err > 4.0)
                fail_msg("%s frame %u field %s: C %.9g, reference %.9g (%.1f ulp of %.3g)", expected_file, k,
                         l->fields[i].name, (double)got.frames[k][i], (double)expected[k][i], err, scale);
            worst = fmax(worst, err);
        }
    }
    print_message("%s: largest difference %.2f ulp of the channel's magnitude\n", expected_file, worst);
}

static void test_pipeline_without_compensation(void **state)
{
    (void)state;
    pipeline_vector(FW_COMP_OFF, "pipeline_scc4_expected_off.csv");
}

static void test_pipeline_compensated_before_the_filter(void **state)
{
    (void)state;
    pipeline_vector(FW_COMP_BEFORE_FILTER, "pipeline_scc4_expected_before.csv");
}

static void test_pipeline_compensated_after_the_filter(void **state)
{
    (void)state;
    pipeline_vector(FW_COMP_AFTER_FILTER, "pipeline_scc4_expected_after.csv");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_encoder_bytes_scc4),
        cmocka_unit_test(test_encoder_bytes_six_dof),
        cmocka_unit_test(test_encoder_bytes_scc4_crc),
        cmocka_unit_test(test_pipeline_without_compensation),
        cmocka_unit_test(test_pipeline_compensated_before_the_filter),
        cmocka_unit_test(test_pipeline_compensated_after_the_filter),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
