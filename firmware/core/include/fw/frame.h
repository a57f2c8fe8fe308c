/* The frame encoder: 8 x 0xFF, frame ID, float32 LE sample counter, float32 LE fields, and the
 * optional checksum in the last slot (docs/contracts.md, "Layout file"). */
#ifndef FW_FRAME_H
#define FW_FRAME_H

#include <stddef.h>
#include <stdint.h>

#define FW_SYNC_LEN 8u
#define FW_SYNC_BYTE 0xFFu
/* A float32 counter is exact up to 2^24; the encoder's caller wraps there (93 h at 50 Hz). */
#define FW_COUNTER_WRAP 16777216u

size_t fw_frame_length(size_t frame_id_len, size_t field_count);
/* Little-endian float32 without pointer casts (memcpy to an integer, then bytes). */
void fw_put_f32le(uint8_t *p, float v);
float fw_get_f32le(const uint8_t *p);
/* Writes one frame; returns its length, or 0 if cap is too small or the ID is empty. */
size_t fw_frame_encode(uint8_t *out, size_t cap, const uint8_t *frame_id, size_t frame_id_len,
                       uint32_t counter, const float *values, size_t count);

/* CRC-16/CCITT-FALSE: polynomial 0x1021, initial value 0xFFFF, no reflection, no final XOR
 * (check value of "123456789": 0x29B1). Pass FW_CRC_INIT, or a previous result to continue it. */
#define FW_CRC_INIT 0xFFFFu
uint16_t fw_crc16(const uint8_t *data, size_t len, uint16_t crc);
/* A layout with a crc field (its last field): writes the CRC of the bytes from the counter (after
 * sync and ID) up to the last slot into that slot, as an integer-valued float32 LE.
 * Returns 0, or -1 if len leaves no room for a counter and the slot. */
int fw_frame_seal(uint8_t *frame, size_t len, size_t frame_id_len);

#endif
