/* Host port: the firmware core on a simulated SCC1300 bus or on recorded samples, frames to a serial device or stdout. */
#include <errno.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "../common_serial.h"
#include "fw/unit.h"
#include "scc1300_sim.h"

static volatile sig_atomic_t stop;
static void on_signal(int sig) { (void)sig; stop = 1; }

typedef struct {
    int fd;
    unsigned long frames;
    int failed;
} output_t;

static void write_frame(void *user, const uint8_t *bytes, size_t len)
{
    output_t *o = user;
    if (port_write_all(o->fd, bytes, len) != 0) {
        o->failed = 1;
        stop = 1;
    }
    o->frames++;
}

static void usage(void)
{
    fprintf(stderr,
            "usage: fw_host [--layout NAME] [--sim | --input SAMPLES.csv] [--output PATH|-] [--baud N]\n"
            "               [--cutoff HZ] [--comp off|before|after] [--frames N] [--realtime] [--commands]\n"
            "               [--sim-rate DPS] [--sim-fail MODULE]\n"
            "  --input: CSV, a header naming the layout's fields in frame order but a crc field\n"
            "           (optionally then 'status'), then one row per %g Hz tick in the frame's units.\n"
            "  --commands: read 'cutoff HZ' / 'comp MODE' lines from stdin while running.\n",
            (double)FW_TICK_HZ);
}

/* One tick period later on the monotonic clock. */
static void next_tick(struct timespec *t)
{
    t->tv_nsec += (long)(1e9 / (double)FW_TICK_HZ);
    while (t->tv_nsec >= 1000000000L) {
        t->tv_nsec -= 1000000000L;
        t->tv_sec++;
    }
}

static void read_commands(fw_unit_t *u)
{
    struct pollfd p = {STDIN_FILENO, POLLIN, 0};
    static char line[128];
    static size_t used;
    while (poll(&p, 1, 0) > 0 && (p.revents & POLLIN)) {
        char c;
        if (read(STDIN_FILENO, &c, 1) != 1)
            return;
        if (c == '\n' || used + 1 >= sizeof line) {
            line[used] = '\0';
            used = 0;
            fprintf(stderr, "fw_host: %s: %s\n", line, fw_unit_command(u, line) == 0 ? "ok" : "refused");
        } else {
            line[used++] = c;
        }
    }
}

/* Fields a samples file gives: all but the crc field (the firmware computes that one). */
static unsigned sampled_fields(const fw_layout_t *l) { return l->field_count - (l->crc ? 1u : 0u); }

/* Parses the header of a samples file: the layout's field names, in order, then maybe status. */
static int read_header(FILE *in, const fw_layout_t *l, int *has_status)
{
    char line[4096];
    if (!fgets(line, sizeof line, in))
        return -1;
    line[strcspn(line, "\r\n")] = '\0';
    char *save = NULL, *tok = strtok_r(line, ",", &save);
    for (unsigned i = 0; i < sampled_fields(l); i++, tok = strtok_r(NULL, ",", &save)) {
        if (!tok || strcmp(tok, l->fields[i].name) != 0) {
            fprintf(stderr, "samples header: column %u is '%s', expected '%s' (layout %s)\n", i + 1,
                    tok ? tok : "(missing)", l->fields[i].name, l->name);
            return -1;
        }
    }
    *has_status = tok && strcmp(tok, "status") == 0;
    if (tok && !*has_status) {
        fprintf(stderr, "samples header: extra column '%s' (only 'status' may follow the fields)\n", tok);
        return -1;
    }
    return 0;
}

static int read_row(FILE *in, const fw_layout_t *l, int has_status, float *v, uint32_t *status, unsigned row)
{
    char line[8192];
    if (!fgets(line, sizeof line, in))
        return 0;
    char *p = line;
    unsigned fields = sampled_fields(l), n = fields + (has_status ? 1u : 0u);
    if (l->crc)
        v[l->field_count - 1u] = 0.0f;
    for (unsigned i = 0; i < n; i++) {
        char *end;
        errno = 0;
        float x = strtof(p, &end); /* accepts nan and inf */
        if (end == p || (*end != ',' && *end != '\n' && *end != '\r' && *end != '\0')) {
            fprintf(stderr, "samples row %u, column %u: not a number\n", row, i + 1);
            return -1;
        }
        if (i < fields)
            v[i] = x;
        else
            *status = (uint32_t)x;
        p = *end == ',' ? end + 1 : end;
    }
    return 1;
}

int main(int argc, char **argv)
{
    const char *layout_name = "scc4", *input = NULL, *output = "-", *comp = "after";
    long baud = 115200, frames_wanted = 0, sim_fail = -1;
    float cutoff = 5.0f, sim_rate = 0.0f;
    int realtime = 0, commands = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--sim")) { input = NULL; continue; }
        if (!strcmp(a, "--realtime")) { realtime = 1; continue; }
        if (!strcmp(a, "--commands")) { commands = 1; continue; }
        if (!strcmp(a, "--help")) { usage(); return 0; }
        if (!v) { usage(); return 2; }
        if (!strcmp(a, "--layout")) layout_name = v;
        else if (!strcmp(a, "--input")) input = v;
        else if (!strcmp(a, "--output")) output = v;
        else if (!strcmp(a, "--baud")) baud = strtol(v, NULL, 10);
        else if (!strcmp(a, "--cutoff")) cutoff = strtof(v, NULL);
        else if (!strcmp(a, "--comp")) comp = v;
        else if (!strcmp(a, "--frames")) frames_wanted = strtol(v, NULL, 10);
        else if (!strcmp(a, "--sim-rate")) sim_rate = strtof(v, NULL);
        else if (!strcmp(a, "--sim-fail")) sim_fail = strtol(v, NULL, 10);
        else { fprintf(stderr, "unknown option %s\n", a); usage(); return 2; }
        i++;
    }
    const fw_layout_t *l = fw_layout_find(layout_name);
    if (!l) {
        fprintf(stderr, "--layout %s: not built in; built in:", layout_name);
        for (size_t i = 0; i < fw_layout_count; i++)
            fprintf(stderr, " %s", fw_layouts[i]->name);
        fprintf(stderr, "\n");
        return 2;
    }
    fw_comp_mode_t mode;
    if (!strcmp(comp, "off")) mode = FW_COMP_OFF;
    else if (!strcmp(comp, "before")) mode = FW_COMP_BEFORE_FILTER;
    else if (!strcmp(comp, "after")) mode = FW_COMP_AFTER_FILTER;
    else { fprintf(stderr, "--comp %s: allowed off, before, after\n", comp); return 2; }

    output_t out = {port_open_output(output, baud), 0, 0};
    if (out.fd < 0)
        return 1;
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    signal(SIGPIPE, on_signal);

    static fw_unit_t unit;
    fw_config_t cfg = {l, FW_TICK_HZ, cutoff, mode, cal_triads, CAL_TRIAD_COUNT, write_frame, &out};
    int rc = fw_unit_init(&unit, &cfg);
    if (rc != FW_UNIT_OK) {
        fprintf(stderr, "fw_host: configuration refused (%d): %s\n", rc,
                rc == FW_UNIT_ERR_CAL ? "the compiled-in calConsts do not fit this layout (use --comp off)"
                : rc == FW_UNIT_ERR_CUTOFF ? "cutoff must be 0 (off) or in (0, 250) Hz"
                                           : "invalid configuration");
        return 2;
    }

    static sim_t sim;
    FILE *in = NULL;
    int has_status = 0;
    if (input) {
        in = fopen(input, "r");
        if (!in || read_header(in, l, &has_status) != 0) {
            if (!in)
                fprintf(stderr, "%s: cannot open: %s\n", input, strerror(errno));
            return 1;
        }
    } else {
        scc_variant_t v[FW_MAX_MODULES];
        for (unsigned m = 0; m < l->module_count; m++)
            v[m] = (scc_variant_t)l->modules[m].variant;
        sim_init(&sim, l->module_count, v);
        for (unsigned m = 0; m < l->module_count; m++)
            sim.m[m].rate_dps = sim_rate;
        if (sim_fail >= 0 && (unsigned long)sim_fail < l->module_count)
            sim.m[sim_fail].stuck = sim.m[sim_fail].dead_after_reset = true;
        /* The layout's chip-select numbers are the simulated bus's: module m on 2m and 2m+1. */
        uint32_t failed = fw_unit_attach(&unit, &sim.bus);
        if (failed)
            fprintf(stderr, "fw_host: start-up failed for modules (bit mask) 0x%x; reported in the frames\n",
                    (unsigned)failed);
    }

    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    unsigned row = 1;
    while (!stop && (frames_wanted <= 0 || out.frames < (unsigned long)frames_wanted)) {
        if (in) {
            float v[FW_MAX_FIELDS];
            uint32_t status = 0;
            int got = read_row(in, l, has_status, v, &status, ++row);
            if (got < 0)
                return 1;
            if (got == 0)
                break;
            fw_unit_process(&unit, v, status);
        } else {
            fw_unit_tick(&unit);
            sim_advance(&sim, (uint32_t)(1000.0f / FW_TICK_HZ));
        }
        if (commands)
            read_commands(&unit);
        if (realtime) {
            next_tick(&t);
            while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, NULL) == EINTR && !stop) {
            }
        }
    }
    if (in)
        fclose(in);
    fprintf(stderr, "fw_host: %lu frames sent\n", out.frames);
    return out.failed ? 1 : 0;
}
