/*
 * suction_gripper: a vendor-style model of the gripper side of the strut, as an FMI 2.0
 * Co-Simulation FMU. It replaces the rigid strut of evoplan's Pinocchio plant: the robot's
 * kinematics stay outside (the importer feeds the mount motion each communication step).
 *
 * Frame S = the F/T sensor frame at the flange (z out of the flange). SI units throughout.
 *
 * Inputs (frame S, held constant over a communication step):
 *   a  linear acceleration of the mount origin, gravity excluded   acceleration_{x,y,z}
 *   g  gravity                                                     gravity_{x,y,z}
 *   w  angular velocity, dw angular acceleration of S              angular_velocity_*, angular_acceleration_*
 * With the specific force s = a - g, a point fixed at r in S accelerates (relative to free fall) by
 *   s + dw x r + w x (w x r).
 *
 * Strut and cup housing (rigid on the sensor): a solid rod of mass m_s, length L, diameter D along +z,
 *   F_s = -m_s (s + dw x c_s + w x (w x c_s)),   T_s = c_s x F_s - (I_s dw + w x I_s w).
 *
 * Object held by the suction cup: mass m, centre of mass c (parameter), inertia I = diag about c.
 * States: d (3) displacement of the centre of mass from c, and tilt p (2) about axes parallel to S's
 * x and y; spring-dampers K = diag(k_lat, k_lat, k_ax), C = diag(c_lat, c_lat, c_ax), k_tilt, c_tilt.
 * In the moving frame S (r = c + d):
 *   m d''  = -m (s + dw x r + w x (w x r) + 2 w x d') - K d - C d'
 *   I p''  = -(I dw + w x I w)_xy - k_tilt p - c_tilt p'          (torsion about z stays rigid)
 * The object acts on the sensor through the cup with
 *   F_o = K d + C d',  M_o = (k_tilt p + c_tilt p', -(I dw + w x I w)_z),  T_o = r x F_o + M_o.
 * Rigid limit (K, k_tilt -> infinity): F_o -> -m (s + dw x c + w x (w x c)), the rigid strut wrench.
 * Integrated with classical Runge-Kutta at a fixed internal step (<= internal_step, dividing the
 * communication step evenly).
 *
 * Seal: pull N = F_o,z (the object pulls the cup along +z), shear S = |F_o,xy|. The object detaches,
 * for good, when N > suction_force or S > friction_coefficient (suction_force - N); then only the strut
 * loads the sensor and `attached` is false.
 *
 * F/T sensor: first-order low-pass of the physical wrench (cutoff sensor_cutoff, 0 = none) plus white
 * Gaussian noise drawn once per communication step (seeded). Accelerometer at the mount: a through a
 * first-order low-pass (accelerometer_cutoff, 0 = none) plus noise.
 * Initialization starts at the quasi-static deflection for the inputs set before
 * fmi2ExitInitializationMode, with the sensor settled.
 */

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#define MODEL_GUID "{5b1c2d0e-7f3a-4e8b-9c61-2a4f0d8e9b17}"
#define TWO_PI 6.283185307179586

/* Real value references, in modelDescription.xml order */
enum {
    /* inputs */
    VR_ACCELERATION = 0, VR_GRAVITY = 3, VR_ANGULAR_VELOCITY = 6, VR_ANGULAR_ACCELERATION = 9,
    /* parameters */
    VR_MASS = 12, VR_COM = 13, VR_INERTIA = 16,
    VR_STRUT_MASS = 19, VR_STRUT_LENGTH, VR_STRUT_DIAMETER,
    VR_STIFFNESS_LATERAL, VR_STIFFNESS_AXIAL, VR_STIFFNESS_TILT,
    VR_DAMPING_LATERAL, VR_DAMPING_AXIAL, VR_DAMPING_TILT,
    VR_SUCTION_FORCE, VR_FRICTION_COEFFICIENT,
    VR_SENSOR_CUTOFF, VR_ACCELEROMETER_CUTOFF,
    VR_FORCE_NOISE_STD, VR_TORQUE_NOISE_STD, VR_ACCELEROMETER_NOISE_STD,
    VR_INTERNAL_STEP,
    /* outputs */
    VR_SENSOR_FORCE = 36, VR_SENSOR_TORQUE = 39, VR_STRUT_FORCE = 42, VR_STRUT_TORQUE = 45,
    VR_ACCELEROMETER = 48,
    N_REALS = 51
};
enum { VR_SEED = 0, N_INTEGERS = 1 };  /* Integer value references */
enum { VR_ATTACHED = 0, N_BOOLEANS = 1 };  /* Boolean value references */

enum { N_STATES = 10 };  /* d (3), d' (3), p (2), p' (2) */

typedef enum { INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED } Mode;

typedef struct {
    fmi2String name;
    const fmi2CallbackFunctions *callbacks;
    Mode mode;
    double time;
    double r[N_REALS];
    int seed;
    int attached;
    double x[N_STATES];
    double wrench_filtered[6];
    double accel_filtered[3];
    uint64_t rng;
} Gripper;

/* ---- start values (the same as in modelDescription.xml) ---------------------------------------- */

static void set_start_values(Gripper *g) {
    double *r = g->r;
    memset(r, 0, sizeof g->r);
    r[VR_MASS] = 1.0;
    r[VR_COM + 2] = 0.075;
    r[VR_INERTIA + 0] = 8.333333333333333e-4;  /* 1 kg cylinder, 100 mm x 50 mm */
    r[VR_INERTIA + 1] = 8.333333333333333e-4;
    r[VR_INERTIA + 2] = 1.25e-3;
    r[VR_STRUT_MASS] = 0.0106;
    r[VR_STRUT_LENGTH] = 0.05;
    r[VR_STRUT_DIAMETER] = 0.01;
    r[VR_STIFFNESS_LATERAL] = 4.0e4;
    r[VR_STIFFNESS_AXIAL] = 2.0e5;
    r[VR_STIFFNESS_TILT] = 50.0;
    r[VR_DAMPING_LATERAL] = 100.0;
    r[VR_DAMPING_AXIAL] = 200.0;
    r[VR_DAMPING_TILT] = 0.1;
    r[VR_SUCTION_FORCE] = 100.0;
    r[VR_FRICTION_COEFFICIENT] = 0.5;
    r[VR_SENSOR_CUTOFF] = 100.0;
    r[VR_ACCELEROMETER_CUTOFF] = 20.0;
    r[VR_FORCE_NOISE_STD] = 0.2;
    r[VR_TORQUE_NOISE_STD] = 0.005;
    r[VR_ACCELEROMETER_NOISE_STD] = 0.05;
    r[VR_INTERNAL_STEP] = 1.0e-4;
    g->seed = 0;
    g->attached = 1;
    memset(g->x, 0, sizeof g->x);
}

/* ---- vector helpers ----------------------------------------------------------------------------- */

static void cross(const double a[3], const double b[3], double out[3]) {
    double c0 = a[1] * b[2] - a[2] * b[1], c1 = a[2] * b[0] - a[0] * b[2], c2 = a[0] * b[1] - a[1] * b[0];
    out[0] = c0; out[1] = c1; out[2] = c2;
}

/* Acceleration relative to free fall of a point fixed at r in S: s + dw x r + w x (w x r). */
static void point_specific_force(const Gripper *g, const double r[3], double out[3]) {
    const double *a = &g->r[VR_ACCELERATION], *grav = &g->r[VR_GRAVITY];
    const double *w = &g->r[VR_ANGULAR_VELOCITY], *dw = &g->r[VR_ANGULAR_ACCELERATION];
    double dw_r[3], w_r[3], w_w_r[3];
    cross(dw, r, dw_r);
    cross(w, r, w_r);
    cross(w, w_r, w_w_r);
    for (int i = 0; i < 3; i++) out[i] = a[i] - grav[i] + dw_r[i] + w_w_r[i];
}

/* I dw + w x (I w) for a diagonal inertia I: the moment a body needs to follow the frame's rotation. */
static void euler_moment(const Gripper *g, const double inertia[3], double out[3]) {
    const double *w = &g->r[VR_ANGULAR_VELOCITY], *dw = &g->r[VR_ANGULAR_ACCELERATION];
    double iw[3] = {inertia[0] * w[0], inertia[1] * w[1], inertia[2] * w[2]}, w_iw[3];
    cross(w, iw, w_iw);
    for (int i = 0; i < 3; i++) out[i] = inertia[i] * dw[i] + w_iw[i];
}

/* ---- strut (rigid) and object (on the cup's spring-dampers) ------------------------------------ */

static void strut_wrench(const Gripper *g, double force[3], double torque[3]) {
    double m = g->r[VR_STRUT_MASS], length = g->r[VR_STRUT_LENGTH], radius = 0.5 * g->r[VR_STRUT_DIAMETER];
    double centre[3] = {0.0, 0.0, 0.5 * length}, sf[3], moment[3], lever[3];
    double ixx = m * (3.0 * radius * radius + length * length) / 12.0;
    double inertia[3] = {ixx, ixx, 0.5 * m * radius * radius};
    point_specific_force(g, centre, sf);
    for (int i = 0; i < 3; i++) force[i] = -m * sf[i];
    cross(centre, force, lever);
    euler_moment(g, inertia, moment);
    for (int i = 0; i < 3; i++) torque[i] = lever[i] - moment[i];
}

static int holds_object(const Gripper *g) { return g->attached && g->r[VR_MASS] > 0.0; }

static void stiffness(const Gripper *g, double k[3], double c[3]) {
    k[0] = k[1] = g->r[VR_STIFFNESS_LATERAL];
    k[2] = g->r[VR_STIFFNESS_AXIAL];
    c[0] = c[1] = g->r[VR_DAMPING_LATERAL];
    c[2] = g->r[VR_DAMPING_AXIAL];
}

/* Force and torque (about the sensor origin) of the object on the sensor, from the state x. */
static void object_wrench(const Gripper *g, const double x[N_STATES], double force[3], double torque[3]) {
    double k[3], c[3], r[3], lever[3], moment[3];
    double k_tilt = g->r[VR_STIFFNESS_TILT], c_tilt = g->r[VR_DAMPING_TILT];
    if (!holds_object(g)) {
        for (int i = 0; i < 3; i++) force[i] = torque[i] = 0.0;
        return;
    }
    stiffness(g, k, c);
    for (int i = 0; i < 3; i++) {
        force[i] = k[i] * x[i] + c[i] * x[3 + i];
        r[i] = g->r[VR_COM + i] + x[i];
    }
    euler_moment(g, &g->r[VR_INERTIA], moment);
    cross(r, force, lever);
    torque[0] = lever[0] + k_tilt * x[6] + c_tilt * x[8];
    torque[1] = lever[1] + k_tilt * x[7] + c_tilt * x[9];
    torque[2] = lever[2] - moment[2];
}

/* dx/dt of the object's states in the moving sensor frame. */
static void derivatives(const Gripper *g, const double x[N_STATES], double dx[N_STATES]) {
    double k[3], c[3], r[3], sf[3], coriolis[3], moment[3];
    double m = g->r[VR_MASS], k_tilt = g->r[VR_STIFFNESS_TILT], c_tilt = g->r[VR_DAMPING_TILT];
    const double *inertia = &g->r[VR_INERTIA], *w = &g->r[VR_ANGULAR_VELOCITY];
    stiffness(g, k, c);
    for (int i = 0; i < 3; i++) r[i] = g->r[VR_COM + i] + x[i];
    point_specific_force(g, r, sf);
    cross(w, &x[3], coriolis);
    euler_moment(g, inertia, moment);
    for (int i = 0; i < 3; i++) {
        dx[i] = x[3 + i];
        dx[3 + i] = -(sf[i] + 2.0 * coriolis[i]) - (k[i] * x[i] + c[i] * x[3 + i]) / m;
    }
    for (int j = 0; j < 2; j++) {
        dx[6 + j] = x[8 + j];
        dx[8 + j] = (-moment[j] - k_tilt * x[6 + j] - c_tilt * x[8 + j]) / inertia[j];
    }
}

static void rk4_step(const Gripper *g, double x[N_STATES], double h) {
    double k1[N_STATES], k2[N_STATES], k3[N_STATES], k4[N_STATES], y[N_STATES];
    int i;
    derivatives(g, x, k1);
    for (i = 0; i < N_STATES; i++) y[i] = x[i] + 0.5 * h * k1[i];
    derivatives(g, y, k2);
    for (i = 0; i < N_STATES; i++) y[i] = x[i] + 0.5 * h * k2[i];
    derivatives(g, y, k3);
    for (i = 0; i < N_STATES; i++) y[i] = x[i] + h * k3[i];
    derivatives(g, y, k4);
    for (i = 0; i < N_STATES; i++) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* Quasi-static deflection for the current inputs: the springs carry the rigid load. */
static void quasi_static_state(const Gripper *g, double x[N_STATES]) {
    double k[3], c[3], sf[3], moment[3], m = g->r[VR_MASS];
    memset(x, 0, N_STATES * sizeof(double));
    if (!holds_object(g)) return;
    stiffness(g, k, c);
    point_specific_force(g, &g->r[VR_COM], sf);
    euler_moment(g, &g->r[VR_INERTIA], moment);
    for (int i = 0; i < 3; i++) x[i] = -m * sf[i] / k[i];
    for (int j = 0; j < 2; j++) x[6 + j] = -moment[j] / g->r[VR_STIFFNESS_TILT];
}

/* The seal: the object comes off when the pull beats the suction or the shear beats friction. */
static void check_seal(Gripper *g) {
    double force[3], torque[3];
    if (!holds_object(g)) return;
    object_wrench(g, g->x, force, torque);
    double pull = force[2], shear = hypot(force[0], force[1]), suction = g->r[VR_SUCTION_FORCE];
    if (pull > suction || shear > g->r[VR_FRICTION_COEFFICIENT] * (suction - pull)) {
        g->attached = 0;
        memset(g->x, 0, sizeof g->x);
    }
}

static void physical_wrench(const Gripper *g, double wrench[6]) {
    double fs[3], ts[3], fo[3], to[3];
    strut_wrench(g, fs, ts);
    object_wrench(g, g->x, fo, to);
    for (int i = 0; i < 3; i++) {
        wrench[i] = fs[i] + fo[i];
        wrench[3 + i] = ts[i] + to[i];
    }
}

/* ---- sensors ------------------------------------------------------------------------------------ */

static double low_pass_gain(double cutoff_hz, double h) {
    return cutoff_hz > 0.0 ? 1.0 - exp(-TWO_PI * cutoff_hz * h) : 1.0;
}

static double uniform(uint64_t *state) {  /* splitmix64, mapped to (0, 1) */
    uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return ((double)(z >> 11) + 0.5) / 9007199254740992.0;
}

static double gaussian(uint64_t *state) {  /* Box-Muller */
    double u1 = uniform(state), u2 = uniform(state);
    return sqrt(-2.0 * log(u1)) * cos(TWO_PI * u2);
}

/* Sensor outputs at the current time: the filtered signals plus noise, and the physical wrench. */
static void update_outputs(Gripper *g) {
    double *r = g->r, wrench[6];
    double force_std = r[VR_FORCE_NOISE_STD], torque_std = r[VR_TORQUE_NOISE_STD];
    physical_wrench(g, wrench);
    for (int i = 0; i < 3; i++) {
        r[VR_STRUT_FORCE + i] = wrench[i];
        r[VR_STRUT_TORQUE + i] = wrench[3 + i];
        r[VR_SENSOR_FORCE + i] = g->wrench_filtered[i] + force_std * gaussian(&g->rng);
        r[VR_SENSOR_TORQUE + i] = g->wrench_filtered[3 + i] + torque_std * gaussian(&g->rng);
        r[VR_ACCELEROMETER + i] = g->accel_filtered[i] + r[VR_ACCELEROMETER_NOISE_STD] * gaussian(&g->rng);
    }
}

/* ---- FMI plumbing ------------------------------------------------------------------------------- */

static void log_error(const Gripper *g, const char *message) {
    if (g->callbacks->logger)
        g->callbacks->logger(g->callbacks->componentEnvironment, g->name, fmi2Error, "logStatusError", "%s", message);
}

static const char *invalid_parameter(const Gripper *g) {
    const double *r = g->r;
    if (r[VR_MASS] < 0.0) return "mass must be >= 0";
    if (r[VR_MASS] > 0.0 && (r[VR_INERTIA] <= 0.0 || r[VR_INERTIA + 1] <= 0.0))
        return "inertia_xx and inertia_yy must be > 0 when mass > 0";
    if (r[VR_STRUT_MASS] < 0.0 || r[VR_STRUT_LENGTH] < 0.0 || r[VR_STRUT_DIAMETER] < 0.0)
        return "strut_mass, strut_length and strut_diameter must be >= 0";
    if (r[VR_STIFFNESS_LATERAL] <= 0.0 || r[VR_STIFFNESS_AXIAL] <= 0.0 || r[VR_STIFFNESS_TILT] <= 0.0)
        return "stiffness_lateral, stiffness_axial and stiffness_tilt must be > 0";
    if (r[VR_DAMPING_LATERAL] < 0.0 || r[VR_DAMPING_AXIAL] < 0.0 || r[VR_DAMPING_TILT] < 0.0)
        return "damping_lateral, damping_axial and damping_tilt must be >= 0";
    if (r[VR_SUCTION_FORCE] < 0.0 || r[VR_FRICTION_COEFFICIENT] < 0.0)
        return "suction_force and friction_coefficient must be >= 0";
    if (r[VR_SENSOR_CUTOFF] < 0.0 || r[VR_ACCELEROMETER_CUTOFF] < 0.0) return "cutoffs must be >= 0 (0 = no filter)";
    if (r[VR_FORCE_NOISE_STD] < 0.0 || r[VR_TORQUE_NOISE_STD] < 0.0 || r[VR_ACCELEROMETER_NOISE_STD] < 0.0)
        return "noise standard deviations must be >= 0";
    if (!(r[VR_INTERNAL_STEP] > 0.0)) return "internal_step must be > 0";
    return NULL;
}

static int is_parameter(fmi2ValueReference vr) { return vr >= VR_MASS && vr < VR_SENSOR_FORCE; }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    (void)c; (void)loggingOn; (void)n; (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; (void)visible; (void)loggingOn;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "suction_gripper is a Co-Simulation FMU with GUID %s", MODEL_GUID);
        return NULL;
    }
    Gripper *g = (Gripper *)functions->allocateMemory(1, sizeof(Gripper));
    if (!g) return NULL;
    g->name = instanceName;
    g->callbacks = functions;
    g->mode = INSTANTIATED;
    set_start_values(g);
    return g;
}

void fmi2FreeInstance(fmi2Component c) {
    Gripper *g = (Gripper *)c;
    if (g) g->callbacks->freeMemory(g);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ((Gripper *)c)->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ((Gripper *)c)->mode = INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Gripper *g = (Gripper *)c;
    const char *problem = invalid_parameter(g);
    if (problem) {
        log_error(g, problem);
        return fmi2Error;
    }
    double wrench[6];
    g->rng = (uint64_t)(uint32_t)g->seed;
    g->attached = 1;
    quasi_static_state(g, g->x);
    check_seal(g);
    physical_wrench(g, wrench);
    memcpy(g->wrench_filtered, wrench, sizeof wrench);
    memcpy(g->accel_filtered, &g->r[VR_ACCELERATION], sizeof g->accel_filtered);
    update_outputs(g);
    g->mode = STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ((Gripper *)c)->mode = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Gripper *g = (Gripper *)c;
    g->mode = INSTANTIATED;
    g->time = 0.0;
    set_start_values(g);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Gripper *g = (Gripper *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REALS) return fmi2Error;
        value[i] = g->r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Gripper *g = (Gripper *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_SEED) return fmi2Error;
        value[i] = g->seed;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Gripper *g = (Gripper *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_ATTACHED) return fmi2Error;
        value[i] = g->attached ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)c; (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Gripper *g = (Gripper *)c;
    for (size_t i = 0; i < nvr; i++) {
        int settable = vr[i] < VR_MASS || (is_parameter(vr[i]) && g->mode != STEPPING);
        if (vr[i] >= N_REALS || !settable) {
            log_error(g, "only inputs can be set after initialization; outputs never");
            return fmi2Error;
        }
        g->r[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Gripper *g = (Gripper *)c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_SEED || g->mode == STEPPING) return fmi2Error;
        g->seed = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)c; (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;  /* `attached` is an output */
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)c; (void)vr; (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

/* FMU state, serialization and directional derivatives are not supported (see modelDescription.xml). */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) { (void)c; (void)state; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) { (void)c; (void)state; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) { (void)c; (void)state; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)c; (void)state; (void)size;
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    (void)c; (void)state; (void)bytes; (void)size;
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    (void)c; (void)bytes; (void)size; (void)state;
    return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknown[], size_t nUnknown,
                                        const fmi2ValueReference known[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)c; (void)unknown; (void)nUnknown; (void)known; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)c; (void)vr; (void)order; (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c; (void)vr; (void)order; (void)value;
    return nvr == 0 ? fmi2OK : fmi2Error;
}

/* Advance from communication point t to t + H with the inputs held: RK4 substeps of the springs, the
 * seal check and the sensor filters after each substep, then fresh sensor noise. */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real H, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    Gripper *g = (Gripper *)c;
    if (g->mode != STEPPING || H <= 0.0) {
        log_error(g, "fmi2DoStep needs an initialized FMU and a positive step");
        return fmi2Error;
    }
    int n = (int)ceil(H / g->r[VR_INTERNAL_STEP] - 1e-9);
    double h = H / (n > 0 ? n : 1), wrench[6];
    double beta_ft = low_pass_gain(g->r[VR_SENSOR_CUTOFF], h);
    double beta_acc = low_pass_gain(g->r[VR_ACCELEROMETER_CUTOFF], h);
    for (int k = 0; k < n; k++) {
        if (holds_object(g)) rk4_step(g, g->x, h);
        check_seal(g);
        physical_wrench(g, wrench);
        for (int i = 0; i < 6; i++) g->wrench_filtered[i] += beta_ft * (wrench[i] - g->wrench_filtered[i]);
        for (int i = 0; i < 3; i++)
            g->accel_filtered[i] += beta_acc * (g->r[VR_ACCELERATION + i] - g->accel_filtered[i]);
    }
    g->time = t + H;
    update_outputs(g);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = ((Gripper *)c)->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}
