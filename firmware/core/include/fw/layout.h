/* The frame layout as C tables (generated from the layout files in src/autocal_core/layouts by tools/gen_layout.py). */
#ifndef FW_LAYOUT_H
#define FW_LAYOUT_H

#include <stddef.h>
#include <stdint.h>

#define FW_MAX_FIELDS 32u
#define FW_MAX_TRIADS 8u
#define FW_MAX_MODULES 8u
#define FW_MAX_FRAME_ID 16u

typedef enum { FW_KIND_ACCEL = 0, FW_KIND_GYRO = 1, FW_KIND_TEMP = 2, FW_KIND_OTHER = 3, FW_KIND_CRC = 4 } fw_kind_t;

/* Where a field's value comes from on the board (the board file's mapping). */
typedef enum {
    FW_SRC_GYRO_RATE = 0,
    FW_SRC_GYRO_TEMP,
    FW_SRC_ACCEL_X,
    FW_SRC_ACCEL_Y,
    FW_SRC_ACCEL_Z,
    FW_SRC_ACCEL_TEMP,
    FW_SRC_STATUS, /* the unit's status word (fw/unit.h), as an exact integer-valued float */
    FW_SRC_ZERO,
    FW_SRC_CRC     /* the frame's checksum (a crc field, always the last): written by fw_frame_seal */
} fw_source_t;

typedef struct {
    const char *name; /* sensor.axis */
    uint8_t kind;     /* fw_kind_t */
    uint8_t source;   /* fw_source_t */
    uint8_t module;   /* index into modules (sensor sources only) */
} fw_field_t;

typedef struct {
    const char *name;
    uint8_t kind;     /* FW_KIND_ACCEL or FW_KIND_GYRO */
    uint8_t field[3]; /* field indices of x, y, z */
} fw_triad_t;

typedef struct {
    uint8_t variant;  /* scc_variant_t */
    uint8_t cs_gyro;
    uint8_t cs_accel;
} fw_module_t;

typedef struct {
    const char *name;
    const uint8_t *frame_id;
    uint8_t frame_id_len;
    float rate_hz;
    uint8_t field_count;
    const fw_field_t *fields;
    uint8_t triad_count;
    const fw_triad_t *triads;
    uint8_t module_count;
    const fw_module_t *modules;
    uint16_t frame_length;
    uint8_t crc;      /* 1: the last field is the frame's CRC-16 (fw/frame.h) */
} fw_layout_t;

/* Defined by the generated fw_layouts.c. */
extern const fw_layout_t *const fw_layouts[];
extern const size_t fw_layout_count;
const fw_layout_t *fw_layout_find(const char *name);

#endif
