/* Butterworth low-pass: K = tan(pi fc / fs), coefficients as in docs/sensor-unit.md. */
#include "fw/lpf2.h"

#include <math.h>

static int design(lpf2_t *f, float sample_hz, float cutoff_hz)
{
    if (!(sample_hz > 0.0f) || !(cutoff_hz > 0.0f) || !(cutoff_hz < 0.5f * sample_hz))
        return -1;
    const double pi = 3.14159265358979323846;
    double k = tan(pi * (double)cutoff_hz / (double)sample_hz);
    double k2 = k * k, r2 = sqrt(2.0);
    double n = 1.0 / (1.0 + r2 * k + k2);
    f->b0 = k2 * n;
    f->b1 = 2.0 * f->b0;
    f->b2 = f->b0;
    f->a1 = 2.0 * (k2 - 1.0) * n;
    f->a2 = (1.0 - r2 * k + k2) * n;
    f->sample_hz = sample_hz;
    f->cutoff_hz = cutoff_hz;
    return 0;
}

int lpf2_init(lpf2_t *f, float sample_hz, float cutoff_hz)
{
    *f = (lpf2_t){0};
    if (design(f, sample_hz, cutoff_hz) != 0) {
        /* Pass-through: y = x. */
        f->b0 = 1.0;
        f->sample_hz = sample_hz;
        f->cutoff_hz = 0.0f;
        return -1;
    }
    return 0;
}

int lpf2_set_cutoff(lpf2_t *f, float cutoff_hz)
{
    lpf2_t next = *f;
    if (design(&next, f->sample_hz, cutoff_hz) != 0)
        return -1;
    *f = next;
    return 0;
}

void lpf2_reset(lpf2_t *f, float sample)
{
    f->x1 = f->x2 = f->y1 = f->y2 = (double)sample;
    f->primed = true;
}

float lpf2_apply(lpf2_t *f, float sample)
{
    if (!isfinite(sample)) {
        f->rejected++;
        return f->primed ? (float)f->y1 : NAN;
    }
    if (!f->primed)
        lpf2_reset(f, sample);
    double x = (double)sample;
    double y = f->b0 * x + f->b1 * f->x1 + f->b2 * f->x2 - f->a1 * f->y1 - f->a2 * f->y2;
    f->x2 = f->x1;
    f->x1 = x;
    f->y2 = f->y1;
    f->y1 = y;
    return (float)y;
}
