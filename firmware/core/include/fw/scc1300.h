/* Murata SCC1300 (gyro + three-axis accelerometer) driver behind a bus context; no hardware access. */
#ifndef FW_SCC1300_H
#define FW_SCC1300_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* The board's bus: full-duplex SPI mode 0, one chip select per sensor half, a delay, a user handle. */
typedef struct {
    int (*spi_transfer)(void *user, const uint8_t *tx, uint8_t *rx, size_t len); /* 0 = ok */
    void (*chip_select)(void *user, uint8_t cs, bool asserted);
    void (*delay_ms)(void *user, uint32_t ms);
    void *user;
} scc_bus_t;

typedef enum { SCC_D02 = 0, SCC_D04 = 1 } scc_variant_t;

/* Gyro registers and bits (docs/sensor-unit.md, Murata's TN92 demo). */
#define SCC_GYRO_RATE 0x00u
#define SCC_GYRO_IC_ID 0x07u
#define SCC_GYRO_STATUS 0x08u
#define SCC_GYRO_TEMP 0x0Au
#define SCC_GYRO_S_OK (1u << 1)
#define SCC_GYRO_LOOPF_OK (1u << 2)
#define SCC_GYRO_SOFT_RESET (1u << 1) /* written to IC_ID */
#define SCC_GYRO_DUMMY 0x0001u        /* a dummy word still needs odd parity */

/* Accelerometer registers (the SCA3100 map; inferred). */
#define SCC_ACC_REVID 0x00u
#define SCC_ACC_CTRL 0x01u
#define SCC_ACC_STATUS 0x02u
#define SCC_ACC_RESET 0x03u
#define SCC_ACC_X_LSB 0x04u
#define SCC_ACC_Z_MSB 0x09u
#define SCC_ACC_TEMP_LSB 0x12u
#define SCC_ACC_TEMP_MSB 0x13u
#define SCC_ACC_INT_STATUS 0x16u
#define SCC_ACC_ID 0x27u
/* The status byte the accelerometer returns while it receives a command. Bit positions are
 * assumed from the SCA3100 family (not confirmed on the part): */
#define SCC_ACC_ST_FRME (1u << 1)  /* the previous command had a frame (parity) error */
#define SCC_ACC_ST_SAT (1u << 2)   /* saturation latched since INT_STATUS was read */
#define SCC_ACC_ST_PORST (1u << 3) /* power-on reset since CTRL was written */

/* Timing of the start-up sequence. */
#define SCC_GYRO_POWER_UP_MS 800u
#define SCC_GYRO_RECHECK_MS 60u
#define SCC_ACC_START_MS 10u
#define SCC_START_ATTEMPTS 3u
/* At run time a failing gyro is cleared and re-read at once; after this many failing reads in a
 * row with LOOPF_OK clear it is soft-reset and left alone for SCC_RESET_HOLDOFF_READS reads
 * (800 ms at 500 Hz) instead of blocking the tick. */
#define SCC_RESET_AFTER_FAILS 50u
#define SCC_RESET_HOLDOFF_READS 400u

/* Scaling (LSB per unit) and nominal ranges. */
#define SCC_D02_GYRO_LSB_PER_DPS 50.0f
#define SCC_D02_ACC_LSB_PER_G 1800.0f
#define SCC_D04_GYRO_LSB_PER_DPS 18.0f
#define SCC_D04_ACC_LSB_PER_G 650.0f
#define SCC_D02_GYRO_RANGE_DPS 100.0f
#define SCC_D02_ACC_RANGE_G 2.0f
#define SCC_D04_GYRO_RANGE_DPS 300.0f
#define SCC_D04_ACC_RANGE_G 6.0f
#define SCC_CODE_MIN (-8192) /* 14-bit outputs: the end codes mean the converter is clipped */
#define SCC_CODE_MAX 8191

/* Temperature conversion, T = REF_C + (count - REF_COUNT) / LSB_PER_C. The public code has no
 * formula and the datasheet was not available offline: these values have the datasheet's form
 * but are NOT confirmed; check them against the SCC1300 datasheet before trusting degC. */
#define SCC_GYRO_TEMP_REF_C 25.0f
#define SCC_GYRO_TEMP_REF_COUNT 0.0f
#define SCC_GYRO_TEMP_LSB_PER_C 14.7f
#define SCC_ACC_TEMP_REF_C 23.0f
#define SCC_ACC_TEMP_REF_COUNT 605.0f
#define SCC_ACC_TEMP_LSB_PER_C (-1.083f)

/* Flags of one sample: what went wrong while reading it. */
#define SCC_FLAG_GYRO_PARITY (1u << 0)  /* a gyro word failed its parity, also after the retry */
#define SCC_FLAG_GYRO_STATUS (1u << 1)  /* S_OK clear, also after clearing and re-reading */
#define SCC_FLAG_GYRO_RESET (1u << 2)   /* the gyro is being soft-reset: no rate this sample */
#define SCC_FLAG_GYRO_SAT (1u << 3)     /* rate outside the range or at an end code */
#define SCC_FLAG_ACC_FRAME (1u << 4)    /* the accelerometer reported a frame error twice */
#define SCC_FLAG_ACC_SAT (1u << 5)      /* an axis outside the range, at an end code, or SAT */
#define SCC_FLAG_BUS (1u << 6)          /* the bus itself failed */
#define SCC_FLAG_FAILED (1u << 7)       /* the start-up sequence could not bring the gyro up */

typedef enum {
    SCC_OK = 0,
    SCC_ERR_BUS = -1,
    SCC_ERR_PARITY = -2,
    SCC_ERR_GYRO_STATUS = -3,
    SCC_ERR_ACC_FRAME = -4,
    SCC_ERR_ARG = -5
} scc_result_t;

typedef struct {
    float rate_dps;      /* NaN when the gyro could not be read */
    float gyro_temp_c;
    float accel_g[3];    /* x, y, z; NaN when the accelerometer could not be read */
    float accel_temp_c;
    uint8_t flags;       /* SCC_FLAG_* */
} scc_sample_t;

typedef struct {
    const scc_bus_t *bus;
    uint8_t cs_gyro;
    uint8_t cs_accel;
    scc_variant_t variant;
    bool failed;               /* start-up could not bring the gyro up (it keeps being retried) */
    uint16_t last_gyro_status; /* data of the last STATUS read */
    uint8_t last_acc_status;
    uint32_t consecutive_fails;
    uint32_t holdoff;          /* reads left before a reset gyro is used again */
    /* counters for diagnostics */
    uint32_t parity_errors;
    uint32_t status_failures;
    uint32_t resets;
    uint32_t saturations;
} scc_t;

/* Odd parity: the bit that makes the number of ones in the word odd. */
uint16_t scc_parity_bit(uint16_t word_without_parity);
bool scc_parity_ok(uint16_t word);
uint16_t scc_gyro_command(uint8_t addr, bool write);
uint8_t scc_acc_command(uint8_t addr, bool write);

int scc_init(scc_t *dev, const scc_bus_t *bus, uint8_t cs_gyro, uint8_t cs_accel, scc_variant_t variant);
/* The start-up sequence; power_up_wait waits the 800 ms first (a board waits once for all modules). */
scc_result_t scc_start(scc_t *dev, bool power_up_wait);
/* Reads one sample of every channel (a few transactions, never blocking on a delay). */
scc_result_t scc_read(scc_t *dev, scc_sample_t *out);

/* Register access (also used by the start-up sequence and tests). */
scc_result_t scc_gyro_read(scc_t *dev, uint8_t addr, uint16_t *status, uint16_t *data);
scc_result_t scc_gyro_write(scc_t *dev, uint8_t addr, uint16_t value, uint16_t *status);
scc_result_t scc_acc_read(scc_t *dev, uint8_t addr, uint8_t *data, size_t n, uint8_t *status);
scc_result_t scc_acc_write(scc_t *dev, uint8_t addr, uint8_t value, uint8_t *status);

float scc_gyro_lsb_per_dps(scc_variant_t v);
float scc_acc_lsb_per_g(scc_variant_t v);
float scc_gyro_range_dps(scc_variant_t v);
float scc_acc_range_g(scc_variant_t v);
float scc_gyro_temp_c(int16_t count);
float scc_acc_temp_c(uint16_t count);

#endif
