/*
 * A cart-pole controller in C, linked against csp-runtime's C ABI (csp-runtime-c).
 *
 *   cargo build --release -p csp-runtime-c
 *   cc -std=c99 -O2 -Icsp-runtime-c/include examples/c/cartpole.c \
 *      target/release/libcsp_runtime_c.a -lm -lpthread -ldl -o cartpole
 *   ./cartpole examples/policies/cartpole/test-task-00.txt
 *
 * Two parts, kept apart on purpose:
 * - The controller (controller_load, controller_act) is what ships: it parses an exported
 *   policy once, then turns each observation into a force command through csp_policy_act_f64,
 *   which allocates nothing.
 * - The plant is the cart-pole of the task the policy was exported for (its force magnitude and
 *   pole half-length, read from the policy file), simulated here in C with the same equations
 *   and operation order as csp-envs' cart-pole (Gymnasium's CartPole with a continuous force).
 *
 * Prints each episode's return (steps balanced, 200 at most) and the mean time of one control
 * step (act and plant step, over --timing-steps steps, 1000000 by default, 0 for none). With
 * --trace it also prints every step's observation and action to 17 significant digits, enough
 * to read back the same doubles ("step x x_dot theta theta_dot action"), which csp-runtime-c's
 * tests compare with the Rust runtime bit for bit.
 *
 * The file is valid C99 and C++17.
 */
#include "csp_runtime.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* ---- the plant: continuous cart-pole ------------------------------------------------------ */

#define GRAVITY 9.8
#define MASS_CART 1.0
#define MASS_POLE 0.1
#define TOTAL_MASS (MASS_CART + MASS_POLE)
#define TAU 0.02
#define X_THRESHOLD 2.4
#define THETA_THRESHOLD (12.0 * 2.0 * 3.141592653589793 / 360.0)
#define HORIZON 200

typedef struct {
    double force_mag; /* N per unit of action */
    double length;    /* pole half-length, m */
    double state[4];  /* x, x_dot, theta, theta_dot */
} Plant;

/* One Euler step of 20 ms under the command `action` (clamped to [-1, 1]); returns 1 when the
 * cart left the track or the pole fell. */
static int plant_step(Plant *p, double action) {
    double a = action < -1.0 ? -1.0 : (action > 1.0 ? 1.0 : action);
    double force = p->force_mag * a;
    double l = p->length;
    double polemass_length = MASS_POLE * l;
    double x = p->state[0], x_dot = p->state[1], theta = p->state[2], theta_dot = p->state[3];
    double s = sin(theta), c = cos(theta);
    double temp = (force + polemass_length * (theta_dot * theta_dot) * s) / TOTAL_MASS;
    double theta_acc =
        (GRAVITY * s - c * temp) / (l * (4.0 / 3.0 - MASS_POLE * (c * c) / TOTAL_MASS));
    double x_acc = temp - polemass_length * theta_acc * c / TOTAL_MASS;
    p->state[0] = x + TAU * x_dot;
    p->state[1] = x_dot + TAU * x_acc;
    p->state[2] = theta + TAU * theta_dot;
    p->state[3] = theta_dot + TAU * theta_acc;
    return fabs(p->state[0]) > X_THRESHOLD || fabs(p->state[2]) > THETA_THRESHOLD;
}

/* A start state uniform in [-0.05, 0.05]^4 from a small portable generator (xorshift64*). */
static void plant_reset(Plant *p, unsigned long long seed) {
    unsigned long long z = seed * 0x9E3779B97F4A7C15ULL + 1;
    int i;
    for (i = 0; i < 4; i++) {
        z ^= z >> 12;
        z ^= z << 25;
        z ^= z >> 27;
        p->state[i] = ((double)((z * 0x2545F4914F6CDD1DULL) >> 11) / 9007199254740992.0 - 0.5) * 0.1;
    }
}

/* ---- the controller: csp-runtime through its C ABI ----------------------------------------- */

/* Reads the whole file at `path` into a new buffer; returns NULL on failure. */
static char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    char *buf = NULL;
    long n;
    if (!f) return NULL;
    if (fseek(f, 0, SEEK_END) == 0 && (n = ftell(f)) >= 0 && fseek(f, 0, SEEK_SET) == 0) {
        buf = (char *)malloc((size_t)n + 1);
        if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) {
            free(buf);
            buf = NULL;
        }
        *len = (size_t)n;
    }
    fclose(f);
    return buf;
}

/* Parses the policy file (JSON when its name ends in .json, else the text format). On failure
 * prints where and why, and returns NULL. */
static CspPolicy *controller_load(const char *path) {
    size_t len = 0, n = strlen(path);
    char *buf = read_file(path, &len);
    CspPolicy *policy = NULL;
    CspError err;
    CspStatus status;
    if (!buf) {
        fprintf(stderr, "%s: cannot read the file\n", path);
        return NULL;
    }
    if (n >= 5 && strcmp(path + n - 5, ".json") == 0) {
        status = csp_policy_from_json(buf, len, &policy, &err);
    } else {
        status = csp_policy_from_text(buf, len, &policy, &err);
    }
    free(buf);
    if (status != CSP_STATUS_OK) {
        /* err.message already says "line L, column C: ..." for syntax errors. */
        fprintf(stderr, "%s: %s (%s)\n", path, err.message, csp_status_str((int)status));
        return NULL;
    }
    return policy;
}

/* The force command for one observation. A NaN or infinite sensor value is refused rather than
 * turned into a command: the caller then applies its safe fallback. */
static CspStatus controller_act(CspPolicy *policy, const double obs[4], double *action) {
    return csp_policy_act_f64(policy, obs, 4, action, 1, NULL);
}

/* Mean time of one act call, over `n` calls on the states of a short closed loop (C99's clock(),
 * processor time). */
static double act_ns(CspPolicy *policy, Plant plant, long n) {
    double action = 0.0, sink = 0.0;
    long i;
    clock_t t0 = clock();
    for (i = 0; i < n; i++) {
        if (i % HORIZON == 0) plant_reset(&plant, (unsigned long long)i);
        controller_act(policy, plant.state, &action);
        sink += action;
        plant_step(&plant, action);
    }
    return sink == sink ? (double)(clock() - t0) / CLOCKS_PER_SEC * 1e9 / (double)n : 0.0;
}

int main(int argc, char **argv) {
    const char *path = NULL;
    int trace = 0, episodes = 5, i, e;
    long timing_steps = 1000000;
    CspPolicy *policy;
    Plant plant;
    const char *family;

    for (i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--trace") == 0) {
            trace = 1;
        } else if (strcmp(argv[i], "--episodes") == 0 && i + 1 < argc) {
            episodes = atoi(argv[++i]);
        } else if (strcmp(argv[i], "--timing-steps") == 0 && i + 1 < argc) {
            timing_steps = atol(argv[++i]);
        } else {
            path = argv[i];
        }
    }
    if (!path) {
        fprintf(stderr,
                "usage: %s POLICY.txt|POLICY.json [--episodes N] [--timing-steps N] [--trace]\n",
                argv[0]);
        return 2;
    }
    policy = controller_load(path);
    if (!policy) return 1;

    family = csp_policy_family(policy);
    if (!family || strcmp(family, "cartpole-fl-ood") != 0 || csp_policy_obs_dim(policy) != 4 ||
        csp_policy_action_dim(policy) != 1) {
        fprintf(stderr, "%s: a cartpole-fl-ood policy (4 observations, 1 action) was expected\n",
                path);
        csp_policy_free(policy);
        return 1;
    }
    if (csp_policy_task_param(policy, "force_mag", &plant.force_mag, NULL) != CSP_STATUS_OK ||
        csp_policy_task_param(policy, "length", &plant.length, NULL) != CSP_STATUS_OK) {
        fprintf(stderr, "%s: the policy does not record its task (force_mag, length)\n", path);
        csp_policy_free(policy);
        return 1;
    }
    printf("policy %s: task force_mag = %g, length = %g\n", path, plant.force_mag, plant.length);

    for (e = 0; e < episodes; e++) {
        int steps = 0, done = 0;
        plant_reset(&plant, (unsigned long long)e);
        while (!done && steps < HORIZON) {
            double action;
            CspStatus status = controller_act(policy, plant.state, &action);
            if (status != CSP_STATUS_OK) {
                fprintf(stderr, "act: %s\n", csp_status_str((int)status));
                action = 0.0; /* the fallback: no force */
            }
            if (trace) {
                printf("step %.17g %.17g %.17g %.17g %.17g\n", plant.state[0], plant.state[1],
                       plant.state[2], plant.state[3], action);
            }
            done = plant_step(&plant, action);
            steps++;
        }
        printf("episode %d: return %d\n", e, steps);
    }
    if (timing_steps > 0) {
        printf("act and plant step: %.0f ns per control step (mean of %ld)\n",
               act_ns(policy, plant, timing_steps), timing_steps);
    }
    csp_policy_free(policy);
    return 0;
}
