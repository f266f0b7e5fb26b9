// khr3hv.flexiforce: a FlexiForce piezoresistive transducer as a MuJoCo
// sensor plugin (see docs/sensor.md for the model, keys and outputs).
//
//   m_s dv/dt = -b_s v - k_s z - k_n z^3 + f_press                     (1)
//   sigma = (96/5) (H W Y / L^4) (z^2 - L z)                           (2)
//   R = R0 (1 + pi sigma),  V_sensor = I R                             (3)
//
// f_press is the contact load through the film (see press_force). The state
// (z, v) lives in plugin_state and is advanced in `advance` by an exponential
// integrator that is exact for the linearised system with the force held over
// the step, in adaptive sub-steps (step doubling) that resolve the cubic
// term; check_dynamics keeps their number small.

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define NOUT 7  // f_press, z, sigma, R, V_sensor, V_out, saturated

enum { CIRCUIT_DIVIDER = 0, CIRCUIT_INVERTING = 1 };

typedef struct {
  double ms, bs, ks, kn, young, length, width, height, pi, r0, rmin, current;
  int circuit;
  double supply, rm, vt, rf;
} Params;

// key, default, lower bound, lower bound inclusive, circuit (-1: any)
typedef struct {
  const char* key;
  double def;
  double lo;
  int lo_inclusive;
  int circuit;
  size_t offset;
} KeySpec;

#define P(field) offsetof(Params, field)
static const KeySpec kKeys[] = {
    {"ms", 2.0e-5, 0, 0, -1, P(ms)},
    {"bs", 20.0, 0, 1, -1, P(bs)},
    {"ks", 1.0e7, 0, 0, -1, P(ks)},
    {"kn", 5.0e17, 0, 1, -1, P(kn)},
    {"young", 4.0e9, 0, 0, -1, P(young)},
    {"length", 9.53e-3, 0, 0, -1, P(length)},
    {"width", 14.0e-3, 0, 0, -1, P(width)},
    {"height", 0.203e-3, 0, 0, -1, P(height)},
    {"pi", 1.6e-6, 0, 1, -1, P(pi)},
    {"r0", 1.0e6, 0, 0, -1, P(r0)},
    {"rmin", 1.0e3, 0, 0, -1, P(rmin)},
    {"current", 1.0e-6, 0, 0, -1, P(current)},
    {"supply", 5.0, 0, 0, CIRCUIT_DIVIDER, P(supply)},
    {"rm", 1.0e5, 0, 0, CIRCUIT_DIVIDER, P(rm)},
    {"vt", 0.5, 0, 0, CIRCUIT_INVERTING, P(vt)},
    {"rf", 1.0e4, 0, 0, CIRCUIT_INVERTING, P(rf)},
};
#undef P
#define NKEY ((int)(sizeof(kKeys) / sizeof(kKeys[0])))

// the attribute list registered with MuJoCo: the numeric keys and `circuit`
static const char* kAttributes[NKEY + 1];

static const char* kCircuitNames[] = {"divider", "inverting"};
#define NCIRCUIT ((int)(sizeof(kCircuitNames) / sizeof(kCircuitNames[0])))

typedef struct {
  Params p;
  int sensor_id;
  int attrlen;
  char* attr;  // the config bytes p was parsed from
} Instance;

static const char* config_value(const mjModel* m, int instance,
                                const char* key) {
  const char* s = mj_getPluginConfig(m, instance, key);
  return (s && s[0]) ? s : NULL;
}

// Limits on eq. (1) that keep `integrate` cheap, checked at F_REF (the
// stiffest and least damped point of any load up to it); khr3hv.sensor
// reads them (khr3hv_flexiforce_limits). A faster film needs sub-steps below 1 ns at a 1 ms
// step; a less damped one rings for thousands of periods after each load
// change (V_out dips below its unloaded value) and every period has to be
// resolved.
#define F_REF 100.0      // [N]
#define OMEGA_MAX 1e8    // natural frequency at F_REF [rad/s]
#define ZETA_MIN 0.002   // damping ratio at F_REF

// The key table and the limits for khr3hv.sensor, which reads its defaults
// and ranges from here (ctypes), so each number is written once. Key i: its
// name, default, whether 0 is allowed, and its circuit (-1: any).
int khr3hv_flexiforce_nkey(void) { return NKEY; }

// circuit i's name (its index in the key table), NULL past the last; the
// first is the default
const char* khr3hv_flexiforce_circuit(int i) {
  return (i >= 0 && i < NCIRCUIT) ? kCircuitNames[i] : NULL;
}

const char* khr3hv_flexiforce_key(int i, double* def, int* lo_inclusive,
                                  int* circuit) {
  if (i < 0 || i >= NKEY) return NULL;
  *def = kKeys[i].def;
  *lo_inclusive = kKeys[i].lo_inclusive;
  *circuit = kKeys[i].circuit;
  return kKeys[i].key;
}

void khr3hv_flexiforce_limits(double* f_ref, double* omega_max,
                              double* zeta_min) {
  *f_ref = F_REF;
  *omega_max = OMEGA_MAX;
  *zeta_min = ZETA_MIN;
}

// the stiffness ks + 3 kn z^2 at the static deflection under force f:
// Newton on ks z + kn z^3 = f from above (monotone, exact for kn = 0)
static double stiffness_at(double ks, double kn, double f) {
  double z = f / ks;
  if (kn > 0) {
    z = fmin(z, cbrt(f / kn));
  }
  for (int i = 0; i < 200; i++) {
    double dz = (ks * z + kn * z * z * z - f) / (ks + 3 * kn * z * z);
    z -= dz;
    if (!(fabs(dz) > 1e-15 * z)) {
      break;
    }
  }
  return ks + 3 * kn * z * z;
}

static int check_dynamics(const Params* p, char* err, int errsz) {
  double k = stiffness_at(p->ks, p->kn, F_REF);
  double omega = sqrt(k / p->ms);
  if (!(omega <= OMEGA_MAX)) {
    double kmax = OMEGA_MAX * OMEGA_MAX * p->ms;
    char other[160];
    if (p->ks < kmax) {
      double z = 3 * F_REF / (2 * p->ks + kmax);  // where ks + 3 kn z^2 = kmax
      snprintf(other, sizeof(other), "'kn' <= %g", (kmax - p->ks) / (3 * z * z));
    } else {
      snprintf(other, sizeof(other), "'ks' <= %g and 'kn' = 0", kmax);
    }
    snprintf(err, errsz,
             "khr3hv.flexiforce: keys 'ms' = %g, 'ks' = %g, 'kn' = %g give a "
             "natural frequency sqrt((ks + 3 kn z^2) / ms) of %g rad/s at "
             "%g N; allowed at most %g rad/s: 'ms' >= %g, or with this ms %s",
             p->ms, p->ks, p->kn, omega, F_REF, OMEGA_MAX,
             k / (OMEGA_MAX * OMEGA_MAX), other);
    return -1;
  }
  double root = sqrt(p->ms) * sqrt(k);  // not sqrt(ms k): no overflow
  double bmin = 2 * ZETA_MIN * root;
  if (!(p->bs >= bmin)) {
    snprintf(err, errsz,
             "khr3hv.flexiforce: key 'bs' = %g gives a damping ratio "
             "bs / (2 sqrt(ms (ks + 3 kn z^2))) of %g at %g N; allowed at "
             "least %g: with these ms, ks, kn the allowed range of 'bs' is "
             "[%g, inf)",
             p->bs, p->bs / (2 * root), F_REF, ZETA_MIN, bmin);
    return -1;
  }
  return 0;
}

// parse and check an instance's config; on failure write a message to err
static int parse_params(const mjModel* m, int instance, Params* p, char* err,
                        int errsz) {
  const char* circuit = config_value(m, instance, "circuit");
  p->circuit = CIRCUIT_DIVIDER;
  if (circuit) {
    p->circuit = -1;
    for (int c = 0; c < NCIRCUIT; c++) {
      if (!strcmp(circuit, kCircuitNames[c])) p->circuit = c;
    }
    if (p->circuit < 0) {
      snprintf(err, errsz,
               "khr3hv.flexiforce: key 'circuit' is '%s'; allowed values: "
               "'%s', '%s'",
               circuit, kCircuitNames[0], kCircuitNames[1]);
      return -1;
    }
  }
  for (int i = 0; i < NKEY; i++) {
    const KeySpec* k = kKeys + i;
    double* dst = (double*)((char*)p + k->offset);
    const char* s = config_value(m, instance, k->key);
    *dst = k->def;
    if (!s) {
      continue;
    }
    if (k->circuit >= 0 && k->circuit != p->circuit) {
      snprintf(err, errsz,
               "khr3hv.flexiforce: key '%s' belongs to circuit '%s', but "
               "circuit is '%s'",
               k->key, kCircuitNames[k->circuit], kCircuitNames[p->circuit]);
      return -1;
    }
    char* end = NULL;
    errno = 0;
    double x = strtod(s, &end);
    const char* range = k->lo_inclusive ? "[0, inf)" : "(0, inf)";
    // an empty value reads as no key at all (MuJoCo stores both as ""), so
    // only a blank one can be told apart: it is not the default either
    if (s[strspn(s, " \t")] == '\0') {
      snprintf(err, errsz,
               "khr3hv.flexiforce: key '%s' is empty; give a number in %s, "
               "or leave the key out for its default",
               k->key, range);
      return -1;
    }
    if (end != s) {
      while (*end == ' ' || *end == '\t') end++;
    }
    if (end == s || *end) {
      snprintf(err, errsz,
               "khr3hv.flexiforce: key '%s' is '%s', not a number; allowed "
               "range %s",
               k->key, s, range);
      return -1;
    }
    // strtod flags under- and overflow with ERANGE; a subnormal result is
    // refused as the Python side refuses it (it would cost precision)
    if (errno == ERANGE || (x != 0 && fabs(x) < DBL_MIN)) {
      snprintf(err, errsz,
               "khr3hv.flexiforce: key '%s' = '%s' is out of range: %s; "
               "allowed range %s",
               k->key, s,
               fabs(x) < 1 ? "below the smallest normal double 2.22507e-308"
                           : "beyond the largest double",
               range);
      return -1;
    }
    if (!isfinite(x) || (k->lo_inclusive ? x < k->lo : x <= k->lo)) {
      snprintf(err, errsz,
               "khr3hv.flexiforce: key '%s' = %g is out of range; allowed "
               "range %s",
               k->key, x, range);
      return -1;
    }
    *dst = x;
  }
  if (p->rmin >= p->r0) {
    snprintf(err, errsz,
             "khr3hv.flexiforce: key 'rmin' = %g must be below 'r0' = %g; "
             "allowed range (0, r0)",
             p->rmin, p->r0);
    return -1;
  }
  return check_dynamics(p, err, errsz);
}

static int find_sensor(const mjModel* m, int instance) {
  for (int i = 0; i < m->nsensor; i++) {
    if (m->sensor_type[i] == mjSENS_PLUGIN && m->sensor_plugin[i] == instance) {
      return i;
    }
  }
  return -1;
}

// check config and attachment; mju_error names the problem
static void check_instance(const mjModel* m, int instance) {
  char err[512];
  Params p;
  if (parse_params(m, instance, &p, err, sizeof(err))) {
    mju_error("%s", err);
  }
}

static void config_bytes(const mjModel* m, int instance, const char** start,
                         int* len) {
  int adr = m->plugin_attradr[instance];
  int next = (instance + 1 < m->nplugin) ? m->plugin_attradr[instance + 1]
                                         : m->npluginattr;
  *start = m->plugin_attr + adr;
  *len = next - adr;
}

// the parameters of this model's instance, reparsed when its config changed
// (per-simulation models in a batch share one mjData per thread)
static const Params* get_params(const mjModel* m, mjData* d, int instance) {
  Instance* inst = (Instance*)d->plugin_data[instance];
  const char* start;
  int len;
  config_bytes(m, instance, &start, &len);
  if (len != inst->attrlen || memcmp(start, inst->attr, len)) {
    char err[512];
    if (parse_params(m, instance, &inst->p, err, sizeof(err))) {
      mju_error("%s", err);
    }
    char* copy = (char*)realloc(inst->attr, len > 0 ? len : 1);
    if (!copy) {
      mju_error("khr3hv.flexiforce: out of memory");
    }
    memcpy(copy, start, len);
    inst->attr = copy;
    inst->attrlen = len;
    inst->sensor_id = find_sensor(m, instance);
  }
  return &inst->p;
}

// load through the film: the contact forces (normal and friction) on the
// site's body from contacts in the site's zone (MuJoCo's touch rule), summed
// and projected on the site's z axis (the film normal, pointing into the
// body), compression positive. On flat ground this is touch's value; side
// contacts (a foot edge against a bump, height-field prism walls) that squeeze
// the pad sideways add nothing, as on a real film.
static mjtNum press_force(const mjModel* m, const mjData* d, int sensor_id) {
  int site = m->sensor_objid[sensor_id];
  int body = m->site_bodyid[site];
  const mjtNum* xmat = d->site_xmat + 9 * site;
  mjtNum axis[3] = {xmat[2], xmat[5], xmat[8]};
  mjtNum total = 0;
  for (int j = 0; j < d->ncon; j++) {
    const mjContact* con = d->contact + j;
    int b0 = con->geom[0] >= 0 ? m->geom_bodyid[con->geom[0]] : -1;
    int b1 = con->geom[1] >= 0 ? m->geom_bodyid[con->geom[1]] : -1;
    if (con->efc_address < 0 || (body != b0 && body != b1)) {
      continue;
    }
    mjtNum f[6], ray[3], fw[3];
    mj_contactForce(m, d, j, f);
    if (f[0] <= 0) {
      continue;
    }
    mju_scl3(ray, con->frame, f[0]);
    mju_normalize3(ray);
    if (body == b1) {
      mju_scl3(ray, ray, -1);
    }
    if (mju_rayGeom(d->site_xpos + 3 * site, xmat, m->site_size + 3 * site,
                    con->pos, ray, m->site_type[site], NULL) < 0) {
      continue;
    }
    // contact frame rows: normal (geom[0] -> geom[1]), two tangents; the
    // force acts on geom[1] along +normal
    mju_mulMatTVec(fw, con->frame, f, 3, 3);
    mjtNum along = mju_dot3(fw, axis);
    total += body == b1 ? along : -along;
  }
  return total > 0 ? total : 0;
}

// one step of length h with force F held, exact for the system linearised at
// (z, v); returns the new state
static void linear_step(const Params* p, double F, double h, double z,
                        double v, double* z1, double* v1) {
  double keff = p->ks + 3 * p->kn * z * z;
  double a = keff / p->ms;  // > 0 since ks > 0
  double half = 0.5 * p->bs / p->ms;
  double zeq = z + (F - p->ks * z - p->kn * z * z * z) / keff;
  double e0 = z - zeq;
  double disc = half * half - a;
  double P, Q;  // P = e^{-half h} C, Q = e^{-half h} S
  if (fabs(disc) * h * h < 1e-8) {
    double eh = exp(-half * h);
    P = eh * (1 + 0.5 * disc * h * h);
    Q = eh * h * (1 + disc * h * h / 6);
  } else if (disc < 0) {
    double w = sqrt(-disc);
    double eh = exp(-half * h);
    P = eh * cos(w * h);
    Q = eh * sin(w * h) / w;
  } else {
    double q = sqrt(disc);
    double slow = exp(-a / (q + half) * h);  // e^{(q - half) h}, no cancellation
    double fast = exp(-(q + half) * h);
    P = 0.5 * (slow + fast);
    Q = 0.5 * (slow - fast) / q;
  }
  *z1 = zeq + (P + Q * half) * e0 + Q * v;
  *v1 = -Q * a * e0 + (P - Q * half) * v;
}

// sub-step tries per timestep (about 3 ms of work): the default sensor
// stays far below it even at 50 x F_REF; a sensor at the limits of
// check_dynamics reaches it in a few timesteps per thousand near F_REF
#define MAX_TRIES 20000

// advance (z, v) over H seconds with the force F held: sub-steps of
// linear_step with step-doubling error control and Richardson extrapolation;
// returns 1 when MAX_TRIES was reached and the rest of the step was taken in
// one linear_step (stable, not error controlled)
static int integrate(const Params* p, double F, double H, double* z,
                     double* v) {
  const double rtol = 1e-7, atol = 1e-15;  // on (z, v / omega) [m]
  const double hmin = H / 1048576;
  double t = 0, h = H;
  int tries = 0;
  while (H - t > 1e-12 * H) {
    if (h > H - t) {
      h = H - t;
    }
    if (++tries > MAX_TRIES) {
      linear_step(p, F, H - t, *z, *v, z, v);
      return 1;
    }
    double z1, v1, zh, vh, z2, v2;
    linear_step(p, F, h, *z, *v, &z1, &v1);
    linear_step(p, F, 0.5 * h, *z, *v, &zh, &vh);
    linear_step(p, F, 0.5 * h, zh, vh, &z2, &v2);
    double w = sqrt((p->ks + 3 * p->kn * z2 * z2) / p->ms);
    double err = hypot(z2 - z1, (v2 - v1) / w) / 3;  // second-order method
    double tol = rtol * hypot(z2, v2 / w) + atol;
    double ratio = err > 0 ? tol / err : 1e30;
    if (ratio < 1 && h > hmin) {
      h = fmax(hmin, h * fmax(0.2, 0.9 * cbrt(ratio)));
      continue;
    }
    *z = z2 + (z2 - z1) / 3;
    *v = v2 + (v2 - v1) / 3;
    t += h;
    // never below hmin: else an accepted failing step shrinks h without end
    h = fmax(hmin, h * fmin(4.0, 0.9 * cbrt(ratio)));
  }
  return 0;
}

static void outputs(const Params* p, double F, double z, mjtNum* out) {
  double L = p->length;
  double sigma = 19.2 * p->height * p->width * p->young / (L * L * L * L) *
                 (z * z - L * z);
  double R = p->r0 * (1 + p->pi * sigma);
  int saturated = R < p->rmin;
  if (saturated) {
    R = p->rmin;
  }
  double vout = p->circuit == CIRCUIT_DIVIDER ? p->supply * p->rm / (p->rm + R)
                                              : p->vt * p->rf / R;
  out[0] = F;
  out[1] = z;
  out[2] = sigma;
  out[3] = R;
  out[4] = p->current * R;
  out[5] = vout;
  out[6] = saturated;
}

// state: z [m], v [m/s], and the number of timesteps that ran out of
// sub-steps (MAX_TRIES): 0 unless the load went far above F_REF
static int ff_nstate(const mjModel* m, int instance) {
  check_instance(m, instance);
  return 3;
}

static int ff_nsensordata(const mjModel* m, int instance, int sensor_id) {
  (void)sensor_id;
  check_instance(m, instance);
  return NOUT;
}

static int ff_init(const mjModel* m, mjData* d, int instance) {
  Instance* inst = (Instance*)calloc(1, sizeof(Instance));
  if (!inst) {
    return -1;
  }
  inst->attrlen = -1;  // parse on first use
  d->plugin_data[instance] = (uintptr_t)inst;
  get_params(m, d, instance);
  int id = inst->sensor_id;
  if (id >= 0 && (m->sensor_objtype[id] != mjOBJ_SITE ||
                  m->sensor_objid[id] < 0 || m->sensor_objid[id] >= m->nsite)) {
    mju_error(
        "khr3hv.flexiforce: sensor %d must be attached to a site "
        "(objtype=\"site\" objname=\"...\")",
        id);
  }
  return 0;
}

static void ff_destroy(mjData* d, int instance) {
  Instance* inst = (Instance*)d->plugin_data[instance];
  if (inst) {
    free(inst->attr);
    free(inst);
  }
  d->plugin_data[instance] = 0;
}

static void ff_reset(const mjModel* m, mjtNum* plugin_state, void* plugin_data,
                     int instance) {
  (void)m;
  (void)plugin_data;
  (void)instance;
  plugin_state[0] = 0;  // z [m]
  plugin_state[1] = 0;  // v [m/s]
  plugin_state[2] = 0;  // timesteps that hit MAX_TRIES
}

static void ff_compute(const mjModel* m, mjData* d, int instance,
                       int capability_bit) {
  (void)capability_bit;
  const Params* p = get_params(m, d, instance);
  int id = ((Instance*)d->plugin_data[instance])->sensor_id;
  if (id < 0) {
    return;
  }
  const mjtNum* state = d->plugin_state + m->plugin_stateadr[instance];
  outputs(p, press_force(m, d, id), state[0], d->sensordata + m->sensor_adr[id]);
}

static void ff_advance(const mjModel* m, mjData* d, int instance) {
  const Params* p = get_params(m, d, instance);
  int id = ((Instance*)d->plugin_data[instance])->sensor_id;
  if (id < 0) {
    return;
  }
  mjtNum* state = d->plugin_state + m->plugin_stateadr[instance];
  double z = state[0], v = state[1];
  state[2] += integrate(p, press_force(m, d, id), m->opt.timestep, &z, &v);
  state[0] = z;
  state[1] = v;
}

mjPLUGIN_LIB_INIT(khr3hv_flexiforce) {
  mjpPlugin plugin;
  mjp_defaultPlugin(&plugin);
  plugin.name = "khr3hv.flexiforce";
  plugin.capabilityflags |= mjPLUGIN_SENSOR;
  for (int i = 0; i < NKEY; i++) {
    kAttributes[i] = kKeys[i].key;
  }
  kAttributes[NKEY] = "circuit";
  plugin.nattribute = NKEY + 1;
  plugin.attributes = kAttributes;
  plugin.needstage = mjSTAGE_ACC;  // contact forces
  plugin.nstate = ff_nstate;
  plugin.nsensordata = ff_nsensordata;
  plugin.init = ff_init;
  plugin.destroy = ff_destroy;
  plugin.reset = ff_reset;
  plugin.compute = ff_compute;
  plugin.advance = ff_advance;
  mjp_registerPlugin(&plugin);
}
