/* A beam simulated in C, driven by the nanobeam pipeline through the
 * actuator library (nbeam_actuator.h).
 *
 * This file is only the hardware: what a reading is and how a command is
 * applied. The library owns the loop (clock, deadlines, holding a late
 * command, the safe command, validation, the end marker, the report and
 * signals), so a driver for a real DAQ card has the same shape: replace
 * beam_read and beam_write with the card's input and output.
 *
 * The "hardware" here is the Duffing beam of section 7.2 of the paper,
 *   x1' = x2,  x2' = -k1 x1 - k2 x1^3 - g u + d(t),
 * integrated with its own RK4, the input limited to [u_min, u_max] by the
 * actuator itself, as an amplifier would.
 *
 * Started by the supervisor as  beam --scenario FILE --prefix P --run-dir DIR
 * (configs/c-actuator.toml); build with `make -C examples/c_actuator`.
 */
#include <math.h>
#include <stdio.h>

#include "nbeam_actuator.h"

struct beam {
    double x[2];     /* deflection and velocity */
    double t;        /* the beam's own time, s */
    double ts;       /* control period, s, from the run's information */
    int substeps;    /* RK4 steps per period */
    double k1, k2, g;
    double u_min, u_max;
};

static const double PI = 3.14159265358979323846;

/* The disturbance of section 7: 0.2 sin(0.1 pi t) + 0.3 sin(0.2 sqrt(t + 1)). */
static double disturbance(double t)
{
    return 0.2 * sin(0.1 * PI * t) + 0.3 * sin(0.2 * sqrt(t + 1.0));
}

static void derivative(const struct beam *b, const double x[2], double u, double t,
                       double dx[2])
{
    dx[0] = x[1];
    dx[1] = -b->k1 * x[0] - b->k2 * x[0] * x[0] * x[0] - b->g * u + disturbance(t);
}

/* One RK4 step of length h with the input held. */
static void rk4_step(struct beam *b, double u, double h)
{
    double k1[2], k2[2], k3[2], k4[2], y[2];
    derivative(b, b->x, u, b->t, k1);
    for (int i = 0; i < 2; i++) y[i] = b->x[i] + 0.5 * h * k1[i];
    derivative(b, y, u, b->t + 0.5 * h, k2);
    for (int i = 0; i < 2; i++) y[i] = b->x[i] + 0.5 * h * k2[i];
    derivative(b, y, u, b->t + 0.5 * h, k3);
    for (int i = 0; i < 2; i++) y[i] = b->x[i] + h * k3[i];
    derivative(b, y, u, b->t + h, k4);
    for (int i = 0; i < 2; i++)
        b->x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    b->t += h;
}

static int beam_start(void *ctx, const struct nbeam_run_info *info)
{
    struct beam *b = ctx;
    b->ts = info->ts;
    return 0;
}

static int beam_read(void *ctx, uint64_t k, double t, struct nbeam_reading *out)
{
    const struct beam *b = ctx;
    (void)k;
    (void)t;
    out->y = b->x[0];
    out->x_measured[0] = b->x[0];
    out->x_measured[1] = b->x[1];
    return 0;
}

static int beam_write(void *ctx, double u, double *applied)
{
    struct beam *b = ctx;
    double v = fmin(fmax(u, b->u_min), b->u_max);
    for (int i = 0; i < b->substeps; i++) rk4_step(b, v, b->ts / b->substeps);
    *applied = v;
    return 0;
}

int main(int argc, char **argv)
{
    struct beam beam = {
        .x = {1.0, 5.0},
        .substeps = 4,
        .k1 = 97.4, .k2 = -19.97, .g = -1.09,
        .u_min = -30.0, .u_max = 10.0,
    };
    const struct nbeam_hardware hw = {
        .abi_version = NBEAM_ABI_VERSION,
        .name = "C beam (examples/c_actuator)",
        .start = beam_start,
        .read = beam_read,
        .write = beam_write,
    };
    return nbeam_actuator_run(argc, argv, &hw, &beam);
}
