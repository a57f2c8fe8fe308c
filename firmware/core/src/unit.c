/* The main loop of the interface firmware, state in fw_unit_t only (no globals). */
#include "fw/unit.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fw/frame.h"

uint32_t fw_status_bits(unsigned module, uint8_t f)
{
    if (module >= FW_STATUS_MODULES)
        return 0;
    uint32_t bits = 0;
    if (f & (SCC_FLAG_GYRO_PARITY | SCC_FLAG_GYRO_STATUS | SCC_FLAG_GYRO_RESET | SCC_FLAG_FAILED | SCC_FLAG_BUS))
        bits |= FW_STATUS_GYRO_FAULT;
    if (f & SCC_FLAG_GYRO_SAT)
        bits |= FW_STATUS_GYRO_SAT;
    if (f & (SCC_FLAG_ACC_FRAME | SCC_FLAG_BUS))
        bits |= FW_STATUS_ACC_FAULT;
    if (f & SCC_FLAG_ACC_SAT)
        bits |= FW_STATUS_ACC_SAT;
    return bits << (module * FW_STATUS_BITS_PER_MODULE);
}

static bool is_sensor_source(uint8_t s) { return s <= FW_SRC_ACCEL_TEMP; }

int fw_unit_init(fw_unit_t *u, const fw_config_t *cfg)
{
    if (!u || !cfg || !cfg->layout || !cfg->write)
        return FW_UNIT_ERR_ARG;
    const fw_layout_t *l = cfg->layout;
    if (l->field_count > FW_MAX_FIELDS || l->module_count > FW_MAX_MODULES ||
        l->frame_id_len > FW_MAX_FRAME_ID || !(l->rate_hz > 0.0f))
        return FW_UNIT_ERR_ARG;
    memset(u, 0, sizeof *u);
    u->cfg = *cfg;
    float ratio = cfg->tick_hz / l->rate_hz;
    long factor = lroundf(ratio);
    if (factor < 1 || factor > 65535 || fabsf(ratio - (float)factor) > 1e-4f * ratio)
        return FW_UNIT_ERR_RATE;
    u->decimation = (uint16_t)factor;
    if (cfg->cutoff_hz != 0.0f && !(cfg->cutoff_hz > 0.0f && cfg->cutoff_hz < 0.5f * cfg->tick_hz))
        return FW_UNIT_ERR_CUTOFF;
    for (unsigned i = 0; i < l->field_count; i++) {
        u->filtered[i] = l->fields[i].kind == FW_KIND_ACCEL || l->fields[i].kind == FW_KIND_GYRO;
        if (u->filtered[i] && cfg->cutoff_hz > 0.0f)
            lpf2_init(&u->filter[i], cfg->tick_hz, cfg->cutoff_hz);
        decimator_init(&u->dec[i], u->decimation);
    }
    u->comp_error = fw_comp_init(&u->comp, l, cfg->cal, cfg->cal_count, NULL);
    if (u->comp_error != FW_COMP_OK && cfg->comp_mode != FW_COMP_OFF)
        return FW_UNIT_ERR_CAL;
    return FW_UNIT_OK;
}

uint32_t fw_unit_attach(fw_unit_t *u, const scc_bus_t *bus)
{
    const fw_layout_t *l = u->cfg.layout;
    uint32_t failed = 0;
    if (l->module_count)
        bus->delay_ms(bus->user, SCC_GYRO_POWER_UP_MS);
    for (unsigned m = 0; m < l->module_count; m++) {
        const fw_module_t *mod = &l->modules[m];
        if (scc_init(&u->modules[m], bus, mod->cs_gyro, mod->cs_accel, (scc_variant_t)mod->variant) != SCC_OK ||
            scc_start(&u->modules[m], false) != SCC_OK)
            failed |= 1u << m;
    }
    u->attached = true;
    u->start_failures = failed;
    return failed;
}

static float sample_value(const scc_sample_t *s, uint8_t source)
{
    switch (source) {
    case FW_SRC_GYRO_RATE: return s->rate_dps;
    case FW_SRC_GYRO_TEMP: return s->gyro_temp_c;
    case FW_SRC_ACCEL_X: return s->accel_g[0];
    case FW_SRC_ACCEL_Y: return s->accel_g[1];
    case FW_SRC_ACCEL_Z: return s->accel_g[2];
    case FW_SRC_ACCEL_TEMP: return s->accel_temp_c;
    default: return 0.0f;
    }
}

int fw_unit_tick(fw_unit_t *u)
{
    const fw_layout_t *l = u->cfg.layout;
    scc_sample_t s[FW_MAX_MODULES];
    float values[FW_MAX_FIELDS];
    uint32_t status = 0;
    if (!u->attached)
        return FW_UNIT_ERR_ARG;
    for (unsigned m = 0; m < l->module_count; m++) {
        scc_read(&u->modules[m], &s[m]);
        status |= fw_status_bits(m, s[m].flags);
    }
    for (unsigned i = 0; i < l->field_count; i++) {
        const fw_field_t *f = &l->fields[i];
        values[i] = is_sensor_source(f->source) ? sample_value(&s[f->module], f->source) : 0.0f;
    }
    return fw_unit_process(u, values, status);
}

int fw_unit_process(fw_unit_t *u, const float *in, uint32_t status)
{
    const fw_layout_t *l = u->cfg.layout;
    float v[FW_MAX_FIELDS];
    memcpy(v, in, sizeof v[0] * l->field_count);
    u->status |= status;
    bool comp = u->comp_error == FW_COMP_OK;
    if (comp && u->cfg.comp_mode == FW_COMP_BEFORE_FILTER)
        fw_comp_apply(&u->comp, v);
    if (u->cfg.cutoff_hz > 0.0f) {
        for (unsigned i = 0; i < l->field_count; i++) {
            if (!u->filtered[i])
                continue;
            /* A refused (non-finite) sample keeps the filter's state and is left out of the mean. */
            float y = lpf2_apply(&u->filter[i], v[i]);
            v[i] = isfinite(v[i]) ? y : NAN;
        }
    }
    if (comp && u->cfg.comp_mode == FW_COMP_AFTER_FILTER)
        fw_comp_apply(&u->comp, v);
    float out[FW_MAX_FIELDS];
    bool done = false;
    for (unsigned i = 0; i < l->field_count; i++)
        done = decimator_push(&u->dec[i], v[i], &out[i]);
    if (!done)
        return 0;
    for (unsigned i = 0; i < l->field_count; i++) {
        uint8_t src = l->fields[i].source;
        if (src == FW_SRC_STATUS)
            out[i] = (float)u->status;
        else if (src == FW_SRC_ZERO || src == FW_SRC_CRC)
            out[i] = 0.0f; /* the CRC is written over the encoded frame below */
        else if (!isfinite(out[i]))
            out[i] = u->held[i]; /* the status word tells the consumer why */
        u->held[i] = out[i];
    }
    u->frame_len = fw_frame_encode(u->frame, sizeof u->frame, l->frame_id, l->frame_id_len, u->counter,
                                   out, l->field_count);
    if (l->crc)
        fw_frame_seal(u->frame, u->frame_len, l->frame_id_len);
    u->counter = (u->counter + 1u) % FW_COUNTER_WRAP;
    u->status = 0;
    u->cfg.write(u->cfg.user, u->frame, u->frame_len);
    return 1;
}

int fw_unit_set_cutoff(fw_unit_t *u, float cutoff_hz)
{
    const fw_layout_t *l = u->cfg.layout;
    if (cutoff_hz == 0.0f) {
        u->cfg.cutoff_hz = 0.0f;
        return 0;
    }
    if (!(cutoff_hz > 0.0f && cutoff_hz < 0.5f * u->cfg.tick_hz))
        return -1;
    bool was_on = u->cfg.cutoff_hz > 0.0f;
    for (unsigned i = 0; i < l->field_count; i++) {
        if (!u->filtered[i])
            continue;
        if (was_on)
            lpf2_set_cutoff(&u->filter[i], cutoff_hz); /* same history, new coefficients */
        else
            lpf2_init(&u->filter[i], u->cfg.tick_hz, cutoff_hz); /* primed by the next sample */
    }
    u->cfg.cutoff_hz = cutoff_hz;
    return 0;
}

int fw_unit_set_comp_mode(fw_unit_t *u, fw_comp_mode_t mode)
{
    if (mode != FW_COMP_OFF && mode != FW_COMP_BEFORE_FILTER && mode != FW_COMP_AFTER_FILTER)
        return -1;
    if (mode != FW_COMP_OFF && u->comp_error != FW_COMP_OK)
        return -1;
    u->cfg.comp_mode = mode;
    return 0;
}

int fw_unit_command(fw_unit_t *u, const char *line)
{
    while (*line == ' ' || *line == '\t')
        line++;
    if (strncmp(line, "cutoff", 6) == 0 && (line[6] == ' ' || line[6] == '\t')) {
        char *end = NULL;
        float hz = strtof(line + 7, &end);
        while (end && (*end == ' ' || *end == '\t' || *end == '\r' || *end == '\n'))
            end++;
        if (!end || end == line + 7 || *end != '\0')
            return -1;
        return fw_unit_set_cutoff(u, hz);
    }
    if (strncmp(line, "comp ", 5) == 0) {
        const char *arg = line + 5;
        size_t n = strcspn(arg, " \t\r\n");
        if (n == 3 && strncmp(arg, "off", 3) == 0)
            return fw_unit_set_comp_mode(u, FW_COMP_OFF);
        if (n == 6 && strncmp(arg, "before", 6) == 0)
            return fw_unit_set_comp_mode(u, FW_COMP_BEFORE_FILTER);
        if (n == 5 && strncmp(arg, "after", 5) == 0)
            return fw_unit_set_comp_mode(u, FW_COMP_AFTER_FILTER);
    }
    return -1;
}
