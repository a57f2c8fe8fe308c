/* Main-loop tests on the simulated unit: frames per tick, status reporting, run-time tuning. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <cmocka.h>

#include "fw/frame.h"
#include "fw/unit.h"
#include "scc1300_sim.h"

typedef struct {
    sim_t sim;
    fw_unit_t unit;
    uint8_t last[FW_MAX_FRAME];
    size_t last_len;
    unsigned frames;
} fx_t;

static void sink(void *user, const uint8_t *bytes, size_t len)
{
    fx_t *fx = user;
    memcpy(fx->last, bytes, len);
    fx->last_len = len;
    fx->frames++;
}

static fx_t fx;

static int field(const fw_layout_t *l, const char *name)
{
    for (int i = 0; i < l->field_count; i++)
        if (strcmp(l->fields[i].name, name) == 0)
            return i;
    fail_msg("no field %s", name);
    return -1;
}

static float value(const fw_layout_t *l, const char *name)
{
    return fw_get_f32le(fx.last + 8 + l->frame_id_len + 4 + 4 * field(l, name));
}

static float counter(const fw_layout_t *l)
{
    return fw_get_f32le(fx.last + 8 + l->frame_id_len);
}

static int setup_scc4(void **state)
{
    memset(&fx, 0, sizeof fx);
    const fw_layout_t *l = fw_layout_find("scc4");
    scc_variant_t v[FW_MAX_MODULES];
    for (unsigned m = 0; m < l->module_count; m++)
        v[m] = (scc_variant_t)l->modules[m].variant;
    sim_init(&fx.sim, l->module_count, v);
    fw_config_t cfg = {l, FW_TICK_HZ, 5.0f, FW_COMP_AFTER_FILTER, cal_triads, CAL_TRIAD_COUNT, sink, &fx};
    assert_int_equal(fw_unit_init(&fx.unit, &cfg), FW_UNIT_OK);
    *state = &fx;
    return 0;
}

static void tick(unsigned n)
{
    for (unsigned i = 0; i < n; i++) {
        fw_unit_tick(&fx.unit);
        sim_advance(&fx.sim, 2);
    }
}

static void test_ten_ticks_make_one_frame_of_the_layout(void **state)
{
    (void)state;
    const fw_layout_t *l = fx.unit.cfg.layout;
    for (unsigned m = 0; m < 4; m++)
        fx.sim.m[m].rate_dps = 10.0 * (m + 1);
    fx.sim.m[2].accel_g[0] = 0.5;
    assert_int_equal(fw_unit_attach(&fx.unit, &fx.sim.bus), 0);
    tick(9);
    assert_int_equal(fx.frames, 0);
    tick(1);
    assert_int_equal(fx.frames, 1);
    assert_int_equal(fx.last_len, 120);
    assert_int_equal(l->frame_length, 120);
    assert_memory_equal(fx.last, "\xFF\xFF\xFF\xFF\xFF\xFF\xFF\xFFSCC4", 12);
    assert_float_equal(counter(l), 0.0f, 0.0f);
    /* Filter primed by the first sample: steady input, steady output. */
    assert_float_equal(value(l, "gyro1.rate"), 10.0f, 1e-5f);
    assert_float_equal(value(l, "gyro3.rate"), 30.0f, 1e-5f);
    assert_float_equal(value(l, "gyro4.rate"), 40.0f, 1e-5f);
    assert_float_equal(value(l, "acc3.x"), 0.5f, 1e-5f);
    assert_float_equal(value(l, "acc3.z"), 1.0f, 1e-5f);
    assert_float_equal(value(l, "acc1.temp"), 25.0f, 1.0f);
    assert_float_equal(value(l, "reserved.r1"), 0.0f, 0.0f); /* status: all well */
    tick(10);
    assert_float_equal(counter(l), 1.0f, 0.0f);
}

static void test_a_module_failing_its_status_is_reported_in_the_frame(void **state)
{
    (void)state;
    const fw_layout_t *l = fx.unit.cfg.layout;
    fx.sim.m[1].stuck = true;
    fx.sim.m[1].dead_after_reset = true;
    /* Start-up retried it and gave up on it: module 2 (index 1) failed. */
    assert_int_equal(fw_unit_attach(&fx.unit, &fx.sim.bus), 1u << 1);
    assert_int_equal(fx.sim.m[1].soft_resets, SCC_START_ATTEMPTS);
    tick(10);
    float status = value(l, "reserved.r1");
    assert_float_equal(status, (float)(FW_STATUS_GYRO_FAULT << (1 * FW_STATUS_BITS_PER_MODULE)), 0.0f);
    /* Never a NaN on the wire (the bridge would drop the frame): 0 until it ever worked. */
    assert_float_equal(value(l, "gyro2.rate"), 0.0f, 0.0f);
    assert_false(isnan(value(l, "gyro1.rate")));
    assert_float_equal(value(l, "acc2.z"), 1.0f, 1e-5f); /* its accelerometer still reports */
}

static void test_a_transient_fault_is_reported_only_in_its_frame(void **state)
{
    (void)state;
    const fw_layout_t *l = fx.unit.cfg.layout;
    fw_unit_attach(&fx.unit, &fx.sim.bus);
    tick(3);
    fx.sim.m[3].corrupt_gyro_words = 2; /* a read and its retry */
    tick(7);
    assert_float_equal(value(l, "reserved.r1"), (float)(FW_STATUS_GYRO_FAULT << (3 * 4)), 0.0f);
    assert_false(isnan(value(l, "gyro4.rate"))); /* 9 good samples of 10 averaged */
    tick(10);
    assert_float_equal(value(l, "reserved.r1"), 0.0f, 0.0f);
}

static void test_a_gyro_lost_mid_run_repeats_its_last_value(void **state)
{
    (void)state;
    const fw_layout_t *l = fx.unit.cfg.layout;
    fw_unit_attach(&fx.unit, &fx.sim.bus);
    fx.sim.m[0].rate_dps = 4.0;
    tick(10);
    fx.sim.m[0].stuck = true;
    fx.sim.m[0].rate_dps = 50.0;
    tick(10);
    assert_float_equal(value(l, "gyro1.rate"), 4.0f, 1e-5f);
    assert_float_equal(value(l, "reserved.r1"), (float)FW_STATUS_GYRO_FAULT, 0.0f);
    for (int i = 0; i < l->field_count; i++)
        assert_true(isfinite(fw_get_f32le(fx.last + 16 + 4 * i)));
}

static void test_saturation_is_reported_in_the_frame(void **state)
{
    (void)state;
    const fw_layout_t *l = fx.unit.cfg.layout;
    fw_unit_attach(&fx.unit, &fx.sim.bus);
    fx.sim.m[0].rate_dps = 150.0; /* D02: beyond 100 deg/s */
    fx.sim.m[2].accel_g[1] = 7.0; /* D04: beyond 6 g */
    tick(10);
    uint32_t status = (uint32_t)value(l, "reserved.r1");
    assert_int_equal(status, FW_STATUS_GYRO_SAT | (FW_STATUS_ACC_SAT << 8));
}

static void test_run_time_commands(void **state)
{
    (void)state;
    fw_unit_attach(&fx.unit, &fx.sim.bus);
    tick(25);
    assert_int_equal(fw_unit_command(&fx.unit, "cutoff 12.5\n"), 0);
    assert_float_equal(fx.unit.cfg.cutoff_hz, 12.5f, 0.0f);
    assert_float_equal(fx.unit.filter[0].cutoff_hz, 12.5f, 0.0f);
    assert_true(fx.unit.filter[0].primed); /* history kept */
    assert_int_equal(fw_unit_command(&fx.unit, "cutoff 300"), -1);
    assert_int_equal(fw_unit_command(&fx.unit, "cutoff abc"), -1);
    assert_int_equal(fw_unit_command(&fx.unit, "comp before"), 0);
    assert_int_equal(fx.unit.cfg.comp_mode, FW_COMP_BEFORE_FILTER);
    assert_int_equal(fw_unit_command(&fx.unit, "comp off"), 0);
    assert_int_equal(fx.unit.cfg.comp_mode, FW_COMP_OFF);
    assert_int_equal(fw_unit_command(&fx.unit, "comp sideways"), -1);
    assert_int_equal(fw_unit_command(&fx.unit, "cutoff 0"), 0); /* filter off */
    assert_int_equal(fw_unit_command(&fx.unit, "cutoff 5"), 0);
    tick(10);
    assert_int_equal(fx.frames, 3);
}

static void test_configuration_errors(void **state)
{
    (void)state;
    fw_unit_t u;
    const fw_layout_t *six = fw_layout_find("six_dof");
    fw_config_t cfg = {six, FW_TICK_HZ, 5.0f, FW_COMP_AFTER_FILTER, cal_triads, CAL_TRIAD_COUNT, sink, &fx};
    /* The default constants are scc4's: they do not fit six_dof. */
    assert_int_equal(fw_unit_init(&u, &cfg), FW_UNIT_ERR_CAL);
    cfg.comp_mode = FW_COMP_OFF;
    assert_int_equal(fw_unit_init(&u, &cfg), FW_UNIT_OK);
    assert_int_equal(fw_unit_set_comp_mode(&u, FW_COMP_BEFORE_FILTER), -1);
    cfg.tick_hz = 333.0f;
    assert_int_equal(fw_unit_init(&u, &cfg), FW_UNIT_ERR_RATE);
    cfg.tick_hz = FW_TICK_HZ;
    cfg.cutoff_hz = 260.0f;
    assert_int_equal(fw_unit_init(&u, &cfg), FW_UNIT_ERR_CUTOFF);
    cfg.write = NULL;
    assert_int_equal(fw_unit_init(&u, &cfg), FW_UNIT_ERR_ARG);
}

static void test_six_dof_frames(void **state)
{
    (void)state;
    fx_t *f = &fx;
    memset(f, 0, sizeof *f);
    const fw_layout_t *l = fw_layout_find("six_dof");
    sim_init(&f->sim, l->module_count, NULL);
    f->sim.m[1].rate_dps = -7.0;
    fw_config_t cfg = {l, FW_TICK_HZ, 0.0f, FW_COMP_OFF, NULL, 0, sink, f};
    assert_int_equal(fw_unit_init(&f->unit, &cfg), FW_UNIT_OK);
    assert_int_equal(fw_unit_attach(&f->unit, &f->sim.bus), 0);
    tick(10);
    assert_int_equal(f->last_len, 48);
    assert_memory_equal(f->last + 8, "IMU6", 4);
    assert_float_equal(value(l, "gyro.y"), -7.0f, 0.0f);
    assert_float_equal(value(l, "acc.z"), 1.0f, 0.0f);
}

static void test_scc4_crc_frames_carry_their_crc(void **state)
{
    (void)state;
    fx_t *f = &fx;
    memset(f, 0, sizeof *f);
    const fw_layout_t *l = fw_layout_find("scc4_crc");
    assert_non_null(l);
    assert_true(l->crc);
    assert_int_equal(l->fields[l->field_count - 1].source, FW_SRC_CRC);
    scc_variant_t v[FW_MAX_MODULES];
    for (unsigned m = 0; m < l->module_count; m++)
        v[m] = (scc_variant_t)l->modules[m].variant;
    sim_init(&f->sim, l->module_count, v);
    f->sim.m[1].rate_dps = -7.0;
    fw_config_t cfg = {l, FW_TICK_HZ, 5.0f, FW_COMP_AFTER_FILTER, cal_triads, CAL_TRIAD_COUNT, sink, f};
    assert_int_equal(fw_unit_init(&f->unit, &cfg), FW_UNIT_OK);
    assert_int_equal(fw_unit_attach(&f->unit, &f->sim.bus), 0);
    for (unsigned k = 0; k < 3; k++) {
        tick(10);
        assert_int_equal(f->last_len, 124);
        assert_int_equal(l->frame_length, 124);
        assert_memory_equal(f->last + 8, "SC4C", 4);
        assert_float_equal(counter(l), (float)k, 0.0f);
        assert_float_equal(value(l, "gyro2.rate"), -7.0f, 1e-5f);
        /* The slot holds the CRC of bytes 12..119 (counter and fields), as an exact float. */
        assert_float_equal(value(l, "frame.crc"), (float)fw_crc16(f->last + 12, 108, FW_CRC_INIT), 0.0f);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_ten_ticks_make_one_frame_of_the_layout, setup_scc4),
        cmocka_unit_test_setup(test_a_module_failing_its_status_is_reported_in_the_frame, setup_scc4),
        cmocka_unit_test_setup(test_a_transient_fault_is_reported_only_in_its_frame, setup_scc4),
        cmocka_unit_test_setup(test_a_gyro_lost_mid_run_repeats_its_last_value, setup_scc4),
        cmocka_unit_test_setup(test_saturation_is_reported_in_the_frame, setup_scc4),
        cmocka_unit_test_setup(test_run_time_commands, setup_scc4),
        cmocka_unit_test_setup(test_configuration_errors, setup_scc4),
        cmocka_unit_test(test_six_dof_frames),
        cmocka_unit_test(test_scc4_crc_frames_carry_their_crc),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
