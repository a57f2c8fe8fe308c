/* Frame encoding with explicit little-endian bytes, independent of the CPU's byte order. */
#include "fw/frame.h"

#include <string.h>

size_t fw_frame_length(size_t frame_id_len, size_t field_count)
{
    return FW_SYNC_LEN + frame_id_len + 4u + 4u * field_count;
}

void fw_put_f32le(uint8_t *p, float v)
{
    uint32_t u;
    memcpy(&u, &v, sizeof u);
    p[0] = (uint8_t)u;
    p[1] = (uint8_t)(u >> 8);
    p[2] = (uint8_t)(u >> 16);
    p[3] = (uint8_t)(u >> 24);
}

float fw_get_f32le(const uint8_t *p)
{
    uint32_t u = (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
    float v;
    memcpy(&v, &u, sizeof v);
    return v;
}

uint16_t fw_crc16(const uint8_t *data, size_t len, uint16_t crc)
{
    /* Bitwise, MSB first: 8 shifts a byte; a frame of the reference layout is ~110 bytes at 50 Hz. */
    for (size_t i = 0; i < len; i++) {
        crc ^= (uint16_t)((unsigned)data[i] << 8);
        for (int b = 0; b < 8; b++)
            crc = (crc & 0x8000u) ? (uint16_t)((unsigned)crc << 1 ^ 0x1021u) : (uint16_t)((unsigned)crc << 1);
    }
    return crc;
}

int fw_frame_seal(uint8_t *frame, size_t len, size_t frame_id_len)
{
    size_t start = FW_SYNC_LEN + frame_id_len;
    if (len < start + 8u)
        return -1;
    fw_put_f32le(frame + len - 4u, (float)fw_crc16(frame + start, len - 4u - start, FW_CRC_INIT));
    return 0;
}

size_t fw_frame_encode(uint8_t *out, size_t cap, const uint8_t *frame_id, size_t frame_id_len,
                       uint32_t counter, const float *values, size_t count)
{
    size_t n = fw_frame_length(frame_id_len, count);
    if (!frame_id_len || n > cap)
        return 0;
    memset(out, FW_SYNC_BYTE, FW_SYNC_LEN);
    memcpy(out + FW_SYNC_LEN, frame_id, frame_id_len);
    uint8_t *p = out + FW_SYNC_LEN + frame_id_len;
    fw_put_f32le(p, (float)(counter % FW_COUNTER_WRAP));
    p += 4;
    for (size_t i = 0; i < count; i++, p += 4)
        fw_put_f32le(p, values[i]);
    return n;
}
