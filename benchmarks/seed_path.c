/* A plain C build of technique 1's seed path, the peer its numba kernel is timed against.
 *
 * The same step as hybridsim.kernels.lock on the seed model (no effect hooks): a sinusoidal piston
 * advanced by the rotation recurrence (re-evaluated every 1024 steps), the bilinear compressibility
 * spring of seed eq. 6, the lock/unlock state machine with unlock and flow reversal located inside
 * the step (Illinois on the same residuals), and the trapezoidal flow step solved in the excess
 * force y = G / F_y - 1 by Newton with a Halley step, from the quadratic predictor of the last three
 * steps.  Work and dissipation are accumulated as the kernel does; the force is recorded every
 * `sample_every` steps (the steps are whole and the samples on the grid, as in the benchmark job).
 *
 * Usage: seed_path X_m omega_rad_s k_N_m c_N_s_m m_kg F_y_N dt_s n_steps sample_every repeats forces.txt
 * Prints the best ns per step over `repeats` runs; writes the sampled forces (N), one per line.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#define LOCKED 0
#define RESYNC_STEPS 1024
#define MAX_NEWTON 60
#define MAX_BISECTIONS 200
#define MAX_SWITCHES 8

typedef struct {
    double amplitude, omega, k, c, m, fy, dt;
    long n_steps, sample_every;
} Job;

static inline double spring(double d, double fy, double k) {
    double corner = 0.5 * fy / k;
    return fabs(d) <= corner ? 2.0 * k * d : k * d + copysign(0.5 * fy, d);
}

/* lock.solve_flow_step for the ideal Bingham valve with field: returns iterations, -1 on failure */
static inline int flow_step(double driving, double inverse_k1, double beta, double fy, double inverse_fy,
                            double *excess, double *magnitude, double *speed) {
    double e = driving * inverse_fy - 1.0, low = 0.0, high = e, y = *excess;
    if (!(low < y && y < high)) y = 0.5 * e;
    for (int it = 0; it < MAX_NEWTON + MAX_BISECTIONS; it++) {
        double w = 1.0 + y;
        double g = beta * (1.0 + 3.0 * y - 2.0 * e) + 3.0 * y;
        double q = ((1.0 + beta) * y - beta * e) * w * w - y * (1.0 + 0.5 * y);
        double y_next;
        if (q > 0.0) {
            high = y;
        } else if (q < 0.0) {
            low = y;
        } else {
            *magnitude = fy * w; *speed = fy * (e - y) * inverse_k1; *excess = y;
            return it;
        }
        double slope = w * g;
        if (slope > 0.0 && it < MAX_NEWTON) {
            double curvature = g + 3.0 * (1.0 + beta) * w;
            double step = q / slope;
            int converged;
            if (curvature * step * step > 4e-16 * slope * (1.0 + y)) {
                double denominator = 1.0 - 0.5 * step * curvature / slope;
                if (denominator > 0.5) {
                    step = step / denominator;
                    y_next = y - step;
                    double ratio = curvature * step / slope;
                    converged = ratio * ratio * fabs(step) <= 4e-16 * (1.0 + y_next);
                } else {
                    y_next = y - step;
                    converged = 0;
                }
            } else {
                y_next = y - step;
                converged = 1;
            }
            if (low <= y_next && y_next <= high) {
                if (converged) {
                    *magnitude = fy * (1.0 + y_next); *speed = fy * (e - y_next) * inverse_k1; *excess = y_next;
                    return it + 1;
                }
            } else {
                y_next = 0.5 * (low + high);
            }
        } else {
            y_next = 0.5 * (low + high);
        }
        if (high - low <= 2e-16 * (1.0 + high)) {
            *magnitude = fy * (1.0 + y_next); *speed = fy * (e - y_next) * inverse_k1; *excess = y_next;
            return it + 1;
        }
        y = y_next;
    }
    return -1;
}

/* the event residuals of kernels/roots.py: unlock (ROOT_UNLOCK) and flow reversal (ROOT_REVERSAL) */
typedef struct { int kind; double direction, t_piece, x1, v1, k, fy, amplitude, omega; } Event;

static inline double residual(const Event *e, double t) {
    double x = e->amplitude * sin(e->omega * t);
    if (e->kind == 0) return e->direction * 2.0 * e->k * (x - e->x1) - e->fy;
    return e->direction * e->k * (x - e->x1 - 0.5 * (t - e->t_piece) * e->v1) - 0.5 * e->fy;
}

/* Illinois between a and b (residuals of opposite signs), to rounding of the time; the answer is
 * the bracket's end on b's side (the event has happened there: the kernel's far-end answer) */
static double locate(const Event *e, double a, double b, double fa, double fb) {
    int side = 0;
    for (int it = 0; it < 200; it++) {
        double t = b - fb * (b - a) / (fb - fa);
        if (!(t > a && t < b)) t = 0.5 * (a + b);
        double f = residual(e, t);
        if ((f > 0.0) == (fb > 0.0)) {
            b = t; fb = f;
            if (side == 1) fa *= 0.5;
            side = 1;
        } else {
            a = t; fa = f;
            if (side == -1) fb *= 0.5;
            side = -1;
        }
        if (b - a <= 4e-16 * fabs(b)) break;
    }
    return b;
}

static inline void state(const Job *j, double s, double c, double *x, double *v, double *a) {
    *x = j->amplitude * s; *v = j->amplitude * j->omega * c; *a = -j->amplitude * j->omega * j->omega * s;
}

static long run(const Job *j, double *forces, double *work_out) {
    const double k = j->k, c = j->c, m = j->m, fy = j->fy, dt = j->dt, snap = 1e-6 * dt;
    const double k1_full = 0.5 * k * dt, inverse_k1_full = 1.0 / k1_full, beta_full = c * inverse_k1_full;
    const double inverse_fy = 1.0 / fy, cos_step = cos(j->omega * dt), sin_step = sin(j->omega * dt);
    double t = 0.0, x1 = 0.0, v1 = 0.0, work = 0.0, dissipation = 0.0, peak = 0.0;
    double sin_phase = 0.0, cos_phase = 1.0, y_1 = 0.0, y_2 = 0.0, y_3 = 0.0, excess_guess = 0.0;
    int mode = LOCKED, history = 0, rotations = 0;
    long n_samples = 0;
    double x_a, v_a, a_a;
    state(j, sin_phase, cos_phase, &x_a, &v_a, &a_a);
    double force_a = spring(x_a - x1, fy, k) + m * a_a;
    for (long step = 0; step <= j->n_steps; step++) {
        if (step % j->sample_every == 0) {
            double x, v, a;
            state(j, sin(j->omega * t), cos(j->omega * t), &x, &v, &a);
            forces[n_samples++] = spring(x - x1, fy, k) + m * a;
        }
        if (step == j->n_steps) break;
        double t_end = (step + 1) * dt;
        if (rotations < RESYNC_STEPS) {
            double s = sin_phase * cos_step + cos_phase * sin_step;
            cos_phase = cos_phase * cos_step - sin_phase * sin_step;
            sin_phase = s;
            rotations++;
        } else {
            sin_phase = sin(j->omega * t_end); cos_phase = cos(j->omega * t_end); rotations = 0;
        }
        double x_b, v_b, a_b;
        state(j, sin_phase, cos_phase, &x_b, &v_b, &a_b);
        double t_piece = t;
        int switches = 0;
        while (t_piece < t_end) {
            if (mode == LOCKED) {
                double corner = 0.5 * fy / k, d_end = x_b - x1;
                if (fabs(d_end) <= corner) {
                    double force_b = spring(d_end, fy, k) + m * a_b;
                    work += 0.5 * (force_a * v_a + force_b * v_b) * (t_end - t_piece);
                    t_piece = t_end;
                    x_a = x_b; v_a = v_b; a_a = a_b; force_a = force_b;
                    continue;
                }
                int direction = d_end > 0.0 ? 1 : -1;
                Event e = {0, direction, t_piece, x1, 0.0, k, fy, j->amplitude, j->omega};
                double f_low = residual(&e, t_piece), t_event = t_piece;
                if (f_low < 0.0) t_event = locate(&e, t_piece, t_end, f_low, direction * 2.0 * k * (x_b - x1) - fy);
                if (t_event > t_piece) {
                    double x_e, v_e, a_e;
                    if (t_event == t_end) { x_e = x_b; v_e = v_b; a_e = a_b; }
                    else state(j, sin(j->omega * t_event), cos(j->omega * t_event), &x_e, &v_e, &a_e);
                    double force_e = spring(x_e - x1, fy, k) + m * a_e;
                    work += 0.5 * (force_a * v_a + force_e * v_e) * (t_event - t_piece);
                    t_piece = t_event;
                    x_a = x_e; v_a = v_e; a_a = a_e; force_a = force_e;
                }
                mode = direction; v1 = 0.0; excess_guess = 0.0; history = 0; switches++;
            } else {
                double h = t_end - t_piece, inverse_k1, beta;
                int sequential = t_piece == t && fabs(h - dt) <= snap;
                if (t_piece == t) { inverse_k1 = inverse_k1_full; beta = beta_full; }
                else { inverse_k1 = 1.0 / (0.5 * k * h); beta = c * inverse_k1; }
                double driving = mode * (k * (x_b - x1 - 0.5 * h * v1)) + 0.5 * fy;
                double spring_start = force_a - m * a_a;
                if (driving > fy) {
                    if (sequential && history >= 3) excess_guess = 3.0 * (y_1 - y_2) + y_3;
                    else if (sequential && history == 2) excess_guess = 2.0 * y_1 - y_2;
                    double magnitude, speed;
                    if (flow_step(driving, inverse_k1, beta, fy, inverse_fy, &excess_guess, &magnitude, &speed) < 0) return -1;
                    if (sequential) { y_3 = y_2; y_2 = y_1; y_1 = excess_guess; history++; } else history = 0;
                    double v1_b = mode * speed, x1_b = x1 + 0.5 * h * (v1 + v1_b), spring_b = mode * magnitude;
                    double force_b = spring_b + m * a_b;
                    work += 0.5 * (force_a * v_a + force_b * v_b) * h;
                    dissipation += 0.5 * (spring_start * v1 + spring_b * v1_b) * h;
                    x1 = x1_b; v1 = v1_b; t_piece = t_end;
                    x_a = x_b; v_a = v_b; a_a = a_b; force_a = force_b;
                } else {
                    Event e = {1, mode, t_piece, x1, v1, k, fy, j->amplitude, j->omega};
                    double f_low = residual(&e, t_piece), t_event = t_piece;
                    if (f_low > 0.0) t_event = locate(&e, t_piece, t_end, f_low, driving - fy);
                    double x_e, v_e, a_e;
                    state(j, sin(j->omega * t_event), cos(j->omega * t_event), &x_e, &v_e, &a_e);
                    double lag = t_event - t_piece;
                    x1 = x1 + 0.5 * lag * v1;
                    double spring_e = spring(x_e - x1, fy, k), force_e = mode * fy + m * a_e;
                    work += 0.5 * (force_a * v_a + force_e * v_e) * lag;
                    dissipation += 0.5 * spring_start * v1 * lag;
                    v1 = 0.0; t_piece = t_event;
                    x_a = x_e; v_a = v_e; a_a = a_e; force_a = spring_e + m * a_e;
                    mode = LOCKED; history = 0; switches++;
                }
            }
            if (switches > MAX_SWITCHES) return -2;
        }
        t = t_end;
        if (fabs(force_a) > peak) peak = fabs(force_a);
    }
    *work_out = work + 1e-300 * (dissipation + peak);
    return n_samples;
}

int main(int argc, char **argv) {
    if (argc != 12) {
        fprintf(stderr, "usage: seed_path X omega k c m F_y dt n_steps sample_every repeats forces.txt\n");
        return 2;
    }
    Job j = {atof(argv[1]), atof(argv[2]), atof(argv[3]), atof(argv[4]), atof(argv[5]), atof(argv[6]), atof(argv[7]),
             atol(argv[8]), atol(argv[9])};
    int repeats = atoi(argv[10]);
    double *forces = malloc(sizeof(double) * (j.n_steps / j.sample_every + 2));
    double best = 1e300, work = 0.0;
    long n = 0;
    for (int r = 0; r < repeats; r++) {
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        n = run(&j, forces, &work);
        clock_gettime(CLOCK_MONOTONIC, &b);
        double elapsed = (b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec);
        if (elapsed < best) best = elapsed;
    }
    if (n < 0) {
        fprintf(stderr, "seed_path: the run failed (status %ld)\n", n);
        return 1;
    }
    FILE *out = fopen(argv[11], "w");
    for (long i = 0; i < n; i++) fprintf(out, "%.17g\n", forces[i]);
    fclose(out);
    printf("%.4f ns/step %.17g J\n", best / j.n_steps * 1e9, work);
    return 0;
}
