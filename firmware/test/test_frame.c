/* Frame encoder tests: exact bytes, little-endian floats, counter wrap, buffer limits, the CRC. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <cmocka.h>

#include "fw/frame.h"

static void test_exact_bytes_of_a_small_frame(void **state)
{
    (void)state;
    const uint8_t id[] = {'I', 'M', 'U', '6'};
    const float values[] = {1.0f, -2.5f, 0.0f};
    uint8_t out[64];
    size_t n = fw_frame_encode(out, sizeof out, id, sizeof id, 3u, values, 3);
    const uint8_t expected[] = {
        0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 'I', 'M', 'U', '6',
        0x00, 0x00, 0x40, 0x40, /* 3.0f */
        0x00, 0x00, 0x80, 0x3F, /* 1.0f */
        0x00, 0x00, 0x20, 0xC0, /* -2.5f */
        0x00, 0x00, 0x00, 0x00,
    };
    assert_int_equal(n, sizeof expected);
    assert_int_equal(n, fw_frame_length(4, 3));
    assert_memory_equal(out, expected, sizeof expected);
}

static void test_float_round_trip_of_special_values(void **state)
{
    (void)state;
    const float v[] = {-0.0f, INFINITY, -INFINITY, 1e-45f, 3.4028235e38f, 16777216.0f};
    uint8_t b[4];
    for (size_t i = 0; i < sizeof v / sizeof v[0]; i++) {
        fw_put_f32le(b, v[i]);
        float back = fw_get_f32le(b);
        assert_memory_equal(&back, &v[i], 4);
    }
    /* An all-ones NaN is four 0xFF bytes: why decoders must check the ID after the sync. */
    const uint8_t ones[4] = {0xFF, 0xFF, 0xFF, 0xFF};
    assert_true(isnan(fw_get_f32le(ones)));
}

static void test_counter_wraps_at_2_pow_24(void **state)
{
    (void)state;
    const uint8_t id[] = {'X'};
    uint8_t out[32];
    fw_frame_encode(out, sizeof out, id, 1, FW_COUNTER_WRAP - 1u, NULL, 0);
    assert_float_equal(fw_get_f32le(out + 9), 16777215.0f, 0.0f);
    fw_frame_encode(out, sizeof out, id, 1, FW_COUNTER_WRAP + 5u, NULL, 0);
    assert_float_equal(fw_get_f32le(out + 9), 5.0f, 0.0f);
}

static void test_refuses_small_buffers_and_empty_ids(void **state)
{
    (void)state;
    const uint8_t id[] = {'S', 'C', 'C', '4'};
    const float v[2] = {1.0f, 2.0f};
    uint8_t out[24];
    assert_int_equal(fw_frame_encode(out, 23, id, 4, 0, v, 2), 0);
    assert_int_equal(fw_frame_encode(out, 24, id, 4, 0, v, 2), 24);
    assert_int_equal(fw_frame_encode(out, 24, id, 0, 0, v, 2), 0);
}

static void test_crc16_is_ccitt_false(void **state)
{
    (void)state;
    const uint8_t check[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
    assert_int_equal(fw_crc16(check, sizeof check, FW_CRC_INIT), 0x29B1);
    assert_int_equal(fw_crc16(check, 0, FW_CRC_INIT), 0xFFFF);
    /* Continued over two pieces: the same register. */
    assert_int_equal(fw_crc16(check + 4, 5, fw_crc16(check, 4, FW_CRC_INIT)), 0x29B1);
}

static void test_seal_writes_the_crc_of_counter_and_fields_into_the_last_slot(void **state)
{
    (void)state;
    const uint8_t id[] = {'X', 'Y', 'C'};
    const float values[] = {1.0f, -2.5f, 0.0f, 123.0f /* the crc slot: overwritten */};
    uint8_t out[64];
    size_t n = fw_frame_encode(out, sizeof out, id, sizeof id, 3u, values, 4);
    assert_int_equal(n, 8u + 3u + 4u + 16u);
    assert_int_equal(fw_frame_seal(out, n, sizeof id), 0);
    uint16_t crc = fw_crc16(out + 11, n - 4u - 11u, FW_CRC_INIT);
    assert_float_equal(fw_get_f32le(out + n - 4u), (float)crc, 0.0f);
    /* Any flipped bit under the CRC changes it. */
    for (size_t i = 11; i < n - 4u; i++)
        for (int b = 0; b < 8; b++) {
            out[i] ^= (uint8_t)(1u << b);
            assert_int_not_equal(fw_crc16(out + 11, n - 4u - 11u, FW_CRC_INIT), crc);
            out[i] ^= (uint8_t)(1u << b);
        }
    /* No room for a counter and the slot. */
    assert_int_equal(fw_frame_seal(out, 8u + 3u + 7u, sizeof id), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_exact_bytes_of_a_small_frame),
        cmocka_unit_test(test_float_round_trip_of_special_values),
        cmocka_unit_test(test_counter_wraps_at_2_pow_24),
        cmocka_unit_test(test_refuses_small_buffers_and_empty_ids),
        cmocka_unit_test(test_crc16_is_ccitt_false),
        cmocka_unit_test(test_seal_writes_the_crc_of_counter_and_fields_into_the_last_slot),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
