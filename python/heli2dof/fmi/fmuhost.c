/* fmuhost: a small FMI 2.0 / 3.0 host that runs a script of FMI calls against FMU binaries.
 *
 * The same source is compiled for Linux (gcc, dlopen) and for Windows (mingw-w64, LoadLibrary,
 * run under wine), so that one script gives two transcripts that can be compared line by line:
 * statuses, log messages and values. Reals travel as the hex bits of the IEEE double, both in
 * the script and in the transcript, so that neither C library's number formatting or parsing
 * takes part in the comparison.
 *
 * Script: one command per line, words separated by blanks; `#` starts a comment. A real is
 * `x` followed by 16 hex digits (its bits), or a decimal number. SLOT is 0..3.
 *   load SLOT 2|3 BINARY                      open the binary of an FMI 2.0 or 3.0 FMU
 *   inst SLOT cs|me NAME GUID|TOKEN [log]     instantiate (with `log`: logging on)
 *   init SLOT START STOP                      setup (FMI 2.0) and enter initialization mode
 *   exitinit SLOT | enterct SLOT | enterevent SLOT | update SLOT
 *   reset SLOT | terminate SLOT | free SLOT
 *   set SLOT r|i|b|e VR=VALUE ...             Real/Float64, Integer/Int32, Boolean, Enumeration
 *   get SLOT r|i|b|e VR ...
 *   step SLOT T H
 *   settime SLOT T | setx SLOT X... | getx SLOT N | getdx SLOT N | getz SLOT N
 *   dd SLOT NU UNKNOWN... NK KNOWN... NS SEED... NO   directional derivative (NS seeds, NO
 *                                             results: the element counts, for FMI 3.0 arrays)
 *   getstate SLOT | setstate SLOT | freestate SLOT
 *   save SLOT FILE | restore SLOT FILE        serialize the saved state to a file, and back
 *   wire SRC VR DST VR                        a connection for `loop` (Real)
 *   record SLOT VR                            a value `loop` prints
 *   unwire                                    forget every wire and record (the next loop's
 *                                             own follow: one script, several loops)
 *   loop N H EVERY T0 SLOT...                 N communication steps of H from T0: at each
 *                                             point the wires in order, the records every
 *                                             EVERY points, then a step of each SLOT in order
 *   time N H PLANT CTRL                       time N closed-loop points (ns per point, wires)
 *   timestep N H SLOT VR...                   time N SetReal(VR..=held values)+DoStep pairs
 * Output: one line per command, `<command> <status> [values]`, and `log <status> <category>
 * <message>` for every message the FMU logs.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"

#ifdef _WIN32
#include <windows.h>
typedef HMODULE lib_t;
static lib_t lib_open(const char *p) { return LoadLibraryA(p); }
static void *lib_sym(lib_t l, const char *n) { return (void *)GetProcAddress(l, n); }
static double now_ns(void) {
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart * 1e9 / (double)f.QuadPart;
}
#else
#include <dlfcn.h>
#include <time.h>
typedef void *lib_t;
static lib_t lib_open(const char *p) { return dlopen(p, RTLD_NOW | RTLD_LOCAL); }
static void *lib_sym(lib_t l, const char *n) { return dlsym(l, n); }
static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}
#endif

#define SLOTS 4
#define MAXW 64
#define MAXV 64

typedef struct {
    lib_t lib;
    int version; /* 2 or 3 */
    int me;
    void *inst;
    void *state;
    /* resolved once at load: the calls the loops and timings make (a lookup per call would
     * cost more than the call) */
    void *get_real, *set_real, *do_step;
} Slot;

static Slot slots[SLOTS];
static int nwires, nrecords;
static int wsrc[MAXW], wdst[MAXW], rslot[MAXW];
static unsigned wsvr[MAXW], wdvr[MAXW], rvr[MAXW];

static void *sym(Slot *s, const char *name) {
    void *f = s->lib ? lib_sym(s->lib, name) : NULL;
    if (!f) {
        printf("missing %s\n", name);
        fflush(stdout);
        exit(3);
    }
    return f;
}
#define FN2(s, name) ((name##TYPE *)sym(s, #name))
#define FN3(s, name) ((name##TYPE *)sym(s, #name))

static void put_real(double v) {
    uint64_t b;
    memcpy(&b, &v, sizeof b);
    printf(" x%016llx", (unsigned long long)b);
}

static double parse_real(const char *t) {
    if (t[0] == 'x') {
        uint64_t b = strtoull(t + 1, NULL, 16);
        double v;
        memcpy(&v, &b, sizeof v);
        return v;
    }
    if (strcmp(t, "nan") == 0) return NAN;
    return strtod(t, NULL);
}

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat,
                 fmi2String fmt, ...) {
    char buf[4096];
    va_list ap;
    (void)env;
    (void)name;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    printf("log %d %s %s\n", (int)st, cat ? cat : "(null)", buf);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status st, fmi3String cat, fmi3String msg) {
    (void)env;
    printf("log %d %s %s\n", (int)st, cat ? cat : "(null)", msg ? msg : "(null)");
}

static const fmi2CallbackFunctions callbacks2 = {logger2, calloc, free, NULL, NULL};

static Slot *slot(const char *t) {
    int i = atoi(t);
    if (i < 0 || i >= SLOTS) {
        printf("bad slot %s\n", t);
        exit(3);
    }
    return &slots[i];
}

/* Set or get values of one type: FMI 2.0 Real/Integer/Boolean (enumerations are Integers),
 * FMI 3.0 Float64/Int32/Boolean/Int64 (enumerations are Int64). */
static int set_values(Slot *s, char type, int n, const unsigned *vr, char **vals) {
    double r[MAXV];
    int iv[MAXV];
    int64_t lv[MAXV];
    bool bv[MAXV];
    int k;
    for (k = 0; k < n; k++) {
        r[k] = parse_real(vals[k]);
        iv[k] = atoi(vals[k]);
        lv[k] = atoll(vals[k]);
        bv[k] = atoi(vals[k]) != 0;
    }
    if (s->version == 2) {
        if (type == 'r') return FN2(s, fmi2SetReal)(s->inst, vr, n, r);
        if (type == 'b') return FN2(s, fmi2SetBoolean)(s->inst, vr, n, iv);
        return FN2(s, fmi2SetInteger)(s->inst, vr, n, iv);
    }
    if (type == 'r') return FN3(s, fmi3SetFloat64)(s->inst, vr, n, r, n);
    if (type == 'b') return FN3(s, fmi3SetBoolean)(s->inst, vr, n, bv, n);
    if (type == 'e') return FN3(s, fmi3SetInt64)(s->inst, vr, n, lv, n);
    {
        int32_t i32[MAXV];
        for (k = 0; k < n; k++) i32[k] = (int32_t)iv[k];
        return FN3(s, fmi3SetInt32)(s->inst, vr, n, i32, n);
    }
}

static int get_values(Slot *s, char type, int n, const unsigned *vr) {
    double r[MAXV] = {0};
    int iv[MAXV] = {0};
    int32_t i32[MAXV] = {0};
    int64_t lv[MAXV] = {0};
    bool bv[MAXV] = {0};
    int st, k;
    if (s->version == 2) {
        if (type == 'r') st = FN2(s, fmi2GetReal)(s->inst, vr, n, r);
        else if (type == 'b') st = FN2(s, fmi2GetBoolean)(s->inst, vr, n, iv);
        else st = FN2(s, fmi2GetInteger)(s->inst, vr, n, iv);
        printf("get %d", st);
        for (k = 0; k < n; k++) {
            if (type == 'r') put_real(r[k]);
            else printf(" %d", iv[k]);
        }
    } else {
        if (type == 'r') st = FN3(s, fmi3GetFloat64)(s->inst, vr, n, r, n);
        else if (type == 'b') st = FN3(s, fmi3GetBoolean)(s->inst, vr, n, bv, n);
        else if (type == 'e') st = FN3(s, fmi3GetInt64)(s->inst, vr, n, lv, n);
        else st = FN3(s, fmi3GetInt32)(s->inst, vr, n, i32, n);
        printf("get %d", st);
        for (k = 0; k < n; k++) {
            if (type == 'r') put_real(r[k]);
            else if (type == 'b') printf(" %d", (int)bv[k]);
            else if (type == 'e') printf(" %lld", (long long)lv[k]);
            else printf(" %d", (int)i32[k]);
        }
    }
    printf("\n");
    return st;
}

static int do_step(Slot *s, double t, double h) {
    if (s->version == 2) return ((fmi2DoStepTYPE *)s->do_step)(s->inst, t, h, fmi2True);
    {
        bool ev = false, term = false, early = false;
        double last = 0;
        return ((fmi3DoStepTYPE *)s->do_step)(s->inst, t, h, true, &ev, &term, &early, &last);
    }
}

static int get_reals(Slot *s, const unsigned *vr, int n, double *v) {
    if (s->version == 2) return ((fmi2GetRealTYPE *)s->get_real)(s->inst, vr, n, v);
    return ((fmi3GetFloat64TYPE *)s->get_real)(s->inst, vr, n, v, n);
}

static int set_reals(Slot *s, const unsigned *vr, int n, const double *v) {
    if (s->version == 2) return ((fmi2SetRealTYPE *)s->set_real)(s->inst, vr, n, v);
    return ((fmi3SetFloat64TYPE *)s->set_real)(s->inst, vr, n, v, n);
}

static int get_real1(Slot *s, unsigned vr, double *v) { return get_reals(s, &vr, 1, v); }

static int set_real1(Slot *s, unsigned vr, double v) { return set_reals(s, &vr, 1, &v); }

/* The wires in order: each source value read, then written to its destination. */
static int couple(void) {
    int k;
    for (k = 0; k < nwires; k++) {
        double v = 0;
        int st = get_real1(&slots[wsrc[k]], wsvr[k], &v);
        if (st > 1) return st;
        st = set_real1(&slots[wdst[k]], wdvr[k], v);
        if (st > 1) return st;
    }
    return 0;
}

static int cmd_loop(int n, double h, int every, double t0, int nord, int *order) {
    int k, j;
    for (k = 0; k <= n; k++) {
        double t = t0 + k * h;
        int st = couple();
        if (st > 1) {
            printf("loop %d at %d\n", st, k);
            return st;
        }
        if (every > 0 && k % every == 0) {
            printf("row");
            put_real(t);
            for (j = 0; j < nrecords; j++) {
                double v = 0;
                get_real1(&slots[rslot[j]], rvr[j], &v);
                put_real(v);
            }
            printf("\n");
        }
        if (k == n) break;
        for (j = 0; j < nord; j++) {
            st = do_step(&slots[order[j]], t, h);
            if (st > 1) {
                printf("loop %d at %d\n", st, k);
                return st;
            }
        }
    }
    printf("loop 0\n");
    return 0;
}

static int save_state(Slot *s, const char *file) {
    size_t size = 0;
    int st;
    unsigned char *buf;
    FILE *f;
    if (s->version == 2) st = FN2(s, fmi2SerializedFMUstateSize)(s->inst, s->state, &size);
    else st = FN3(s, fmi3SerializedFMUStateSize)(s->inst, s->state, &size);
    if (st > 1) return st;
    buf = malloc(size ? size : 1);
    if (s->version == 2)
        st = FN2(s, fmi2SerializeFMUstate)(s->inst, s->state, (fmi2Byte *)buf, size);
    else st = FN3(s, fmi3SerializeFMUState)(s->inst, s->state, buf, size);
    if (st <= 1) {
        f = fopen(file, "wb");
        if (!f || fwrite(buf, 1, size, f) != size) st = 9;
        if (f) fclose(f);
    }
    free(buf);
    return st;
}

static int restore_state(Slot *s, const char *file) {
    FILE *f = fopen(file, "rb");
    long size;
    unsigned char *buf;
    int st;
    if (!f) return 9;
    fseek(f, 0, SEEK_END);
    size = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = malloc(size ? (size_t)size : 1);
    if (fread(buf, 1, (size_t)size, f) != (size_t)size) {
        fclose(f);
        free(buf);
        return 9;
    }
    fclose(f);
    if (s->version == 2)
        st = FN2(s, fmi2DeSerializeFMUstate)(s->inst, (fmi2Byte *)buf, (size_t)size, &s->state);
    else st = FN3(s, fmi3DeserializeFMUState)(s->inst, buf, (size_t)size, &s->state);
    free(buf);
    if (st <= 1) {
        if (s->version == 2) st = FN2(s, fmi2SetFMUstate)(s->inst, s->state);
        else st = FN3(s, fmi3SetFMUState)(s->inst, s->state);
    }
    return st;
}

static int run_line(int argc, char **argv) {
    const char *c = argv[0];
    /* time and timestep name their slot third, loop none; every other command first */
    int counted = !strcmp(c, "time") || !strcmp(c, "timestep");
    Slot *s = !strcmp(c, "loop") ? NULL
              : counted          ? (argc > 3 ? slot(argv[3]) : NULL)
                                 : (argc > 1 ? slot(argv[1]) : NULL);
    int st = 0, k;
    if (!strcmp(c, "load")) {
        s->version = atoi(argv[2]);
        s->lib = lib_open(argv[3]);
        printf("load %d\n", s->lib ? 0 : 9);
        if (s->lib) {
            s->get_real = sym(s, s->version == 2 ? "fmi2GetReal" : "fmi3GetFloat64");
            s->set_real = sym(s, s->version == 2 ? "fmi2SetReal" : "fmi3SetFloat64");
            s->do_step = sym(s, s->version == 2 ? "fmi2DoStep" : "fmi3DoStep");
        }
        return 0;
    }
    if (!strcmp(c, "inst")) {
        int log_on = argc > 5 && !strcmp(argv[5], "log");
        s->me = !strcmp(argv[2], "me");
        if (s->version == 2) {
            s->inst = FN2(s, fmi2Instantiate)(argv[3], s->me ? fmi2ModelExchange : fmi2CoSimulation,
                                              argv[4], "file:///", &callbacks2, fmi2False,
                                              log_on);
        } else if (s->me) {
            s->inst = FN3(s, fmi3InstantiateModelExchange)(argv[3], argv[4], "file:///", false,
                                                           log_on, NULL, logger3);
        } else {
            s->inst = FN3(s, fmi3InstantiateCoSimulation)(argv[3], argv[4], "file:///", false,
                                                          log_on, false, false, NULL, 0, NULL,
                                                          logger3, NULL);
        }
        printf("inst %s\n", s->inst ? "ok" : "null");
        return 0;
    }
    if (!strcmp(c, "init")) {
        double t0 = parse_real(argv[2]), t1 = parse_real(argv[3]);
        if (s->version == 2) {
            st = FN2(s, fmi2SetupExperiment)(s->inst, fmi2False, 0, t0, fmi2True, t1);
            if (st <= 1) st = FN2(s, fmi2EnterInitializationMode)(s->inst);
        } else {
            st = FN3(s, fmi3EnterInitializationMode)(s->inst, false, 0, t0, true, t1);
        }
    } else if (!strcmp(c, "exitinit")) {
        st = s->version == 2 ? FN2(s, fmi2ExitInitializationMode)(s->inst)
                             : FN3(s, fmi3ExitInitializationMode)(s->inst);
    } else if (!strcmp(c, "enterct")) {
        st = s->version == 2 ? FN2(s, fmi2EnterContinuousTimeMode)(s->inst)
                             : FN3(s, fmi3EnterContinuousTimeMode)(s->inst);
    } else if (!strcmp(c, "enterevent")) {
        st = s->version == 2 ? FN2(s, fmi2EnterEventMode)(s->inst)
                             : FN3(s, fmi3EnterEventMode)(s->inst);
    } else if (!strcmp(c, "update")) {
        if (s->version == 2) {
            fmi2EventInfo ei;
            memset(&ei, 0, sizeof ei);
            st = FN2(s, fmi2NewDiscreteStates)(s->inst, &ei);
            printf("update %d %d %d %d %d", st, ei.newDiscreteStatesNeeded,
                   ei.valuesOfContinuousStatesChanged, ei.nominalsOfContinuousStatesChanged,
                   ei.nextEventTimeDefined);
            put_real(ei.nextEventTimeDefined ? ei.nextEventTime : 0.0);
        } else {
            bool need = 0, term = 0, nom = 0, val = 0, def = 0;
            double next = 0;
            st = FN3(s, fmi3UpdateDiscreteStates)(s->inst, &need, &term, &nom, &val, &def, &next);
            printf("update %d %d %d %d %d", st, need, val, nom, def);
            put_real(def ? next : 0.0);
        }
        printf("\n");
        return st;
    } else if (!strcmp(c, "reset")) {
        st = s->version == 2 ? FN2(s, fmi2Reset)(s->inst) : FN3(s, fmi3Reset)(s->inst);
    } else if (!strcmp(c, "terminate")) {
        st = s->version == 2 ? FN2(s, fmi2Terminate)(s->inst) : FN3(s, fmi3Terminate)(s->inst);
    } else if (!strcmp(c, "free")) {
        if (s->version == 2) FN2(s, fmi2FreeInstance)(s->inst);
        else FN3(s, fmi3FreeInstance)(s->inst);
        s->inst = NULL;
    } else if (!strcmp(c, "set")) {
        unsigned vr[MAXV];
        char *vals[MAXV];
        int n = argc - 3;
        for (k = 0; k < n && k < MAXV; k++) {
            char *eq = strchr(argv[3 + k], '=');
            vr[k] = (unsigned)strtoul(argv[3 + k], NULL, 10);
            vals[k] = eq ? eq + 1 : argv[3 + k];
        }
        st = set_values(s, argv[2][0], n, vr, vals);
    } else if (!strcmp(c, "get")) {
        unsigned vr[MAXV];
        int n = argc - 3;
        for (k = 0; k < n && k < MAXV; k++) vr[k] = (unsigned)strtoul(argv[3 + k], NULL, 10);
        return get_values(s, argv[2][0], n, vr);
    } else if (!strcmp(c, "step")) {
        st = do_step(s, parse_real(argv[2]), parse_real(argv[3]));
    } else if (!strcmp(c, "settime")) {
        st = s->version == 2 ? FN2(s, fmi2SetTime)(s->inst, parse_real(argv[2]))
                             : FN3(s, fmi3SetTime)(s->inst, parse_real(argv[2]));
    } else if (!strcmp(c, "setx")) {
        double x[MAXV];
        int n = argc - 2;
        for (k = 0; k < n; k++) x[k] = parse_real(argv[2 + k]);
        st = s->version == 2 ? FN2(s, fmi2SetContinuousStates)(s->inst, x, n)
                             : FN3(s, fmi3SetContinuousStates)(s->inst, x, n);
    } else if (!strcmp(c, "getx") || !strcmp(c, "getdx") || !strcmp(c, "getz")) {
        double x[MAXV] = {0};
        int n = atoi(argv[2]);
        if (s->version == 2) {
            if (c[3] == 'x') st = FN2(s, fmi2GetContinuousStates)(s->inst, x, n);
            else if (c[3] == 'd') st = FN2(s, fmi2GetDerivatives)(s->inst, x, n);
            else st = FN2(s, fmi2GetEventIndicators)(s->inst, x, n);
        } else {
            if (c[3] == 'x') st = FN3(s, fmi3GetContinuousStates)(s->inst, x, n);
            else if (c[3] == 'd') st = FN3(s, fmi3GetContinuousStateDerivatives)(s->inst, x, n);
            else st = FN3(s, fmi3GetEventIndicators)(s->inst, x, n);
        }
        printf("%s %d", c, st);
        for (k = 0; k < n; k++) put_real(x[k]);
        printf("\n");
        return st;
    } else if (!strcmp(c, "dd")) {
        unsigned u[MAXV], kn[MAXV];
        double seed[MAXV], out[MAXV] = {0};
        int nu = atoi(argv[2]), nk, ns, no, i = 3;
        for (k = 0; k < nu; k++) u[k] = (unsigned)atoi(argv[i++]);
        nk = atoi(argv[i++]);
        for (k = 0; k < nk; k++) kn[k] = (unsigned)atoi(argv[i++]);
        ns = atoi(argv[i++]);
        for (k = 0; k < ns; k++) seed[k] = parse_real(argv[i++]);
        no = atoi(argv[i]);
        if (s->version == 2)
            st = FN2(s, fmi2GetDirectionalDerivative)(s->inst, u, nu, kn, nk, seed, out);
        else
            st = FN3(s, fmi3GetDirectionalDerivative)(s->inst, u, nu, kn, nk, seed, ns, out, no);
        printf("dd %d", st);
        for (k = 0; k < no; k++) put_real(out[k]);
        printf("\n");
        return st;
    } else if (!strcmp(c, "getstate")) {
        st = s->version == 2 ? FN2(s, fmi2GetFMUstate)(s->inst, &s->state)
                             : FN3(s, fmi3GetFMUState)(s->inst, &s->state);
    } else if (!strcmp(c, "setstate")) {
        st = s->version == 2 ? FN2(s, fmi2SetFMUstate)(s->inst, s->state)
                             : FN3(s, fmi3SetFMUState)(s->inst, s->state);
    } else if (!strcmp(c, "freestate")) {
        st = s->version == 2 ? FN2(s, fmi2FreeFMUstate)(s->inst, &s->state)
                             : FN3(s, fmi3FreeFMUState)(s->inst, &s->state);
    } else if (!strcmp(c, "save")) {
        st = save_state(s, argv[2]);
    } else if (!strcmp(c, "restore")) {
        st = restore_state(s, argv[2]);
    } else if (!strcmp(c, "wire")) {
        wsrc[nwires] = atoi(argv[1]);
        wsvr[nwires] = (unsigned)atoi(argv[2]);
        wdst[nwires] = atoi(argv[3]);
        wdvr[nwires] = (unsigned)atoi(argv[4]);
        nwires++;
        return 0;
    } else if (!strcmp(c, "unwire")) {
        nwires = nrecords = 0;
        printf("unwire 0\n");
        return 0;
    } else if (!strcmp(c, "record")) {
        rslot[nrecords] = atoi(argv[1]);
        rvr[nrecords] = (unsigned)atoi(argv[2]);
        nrecords++;
        return 0;
    } else if (!strcmp(c, "loop")) {
        int order[SLOTS];
        for (k = 0; k < argc - 5 && k < SLOTS; k++) order[k] = atoi(argv[5 + k]);
        return cmd_loop(atoi(argv[1]), parse_real(argv[2]), atoi(argv[3]), parse_real(argv[4]),
                        argc - 5, order);
    } else if (!strcmp(c, "time")) {
        /* ns per closed-loop point: the wires and a step of each FMU, nothing recorded */
        int n = atoi(argv[1]), j;
        double h = parse_real(argv[2]), t0 = now_ns();
        int order[2];
        order[0] = atoi(argv[4]);
        order[1] = atoi(argv[3]);
        for (k = 0; k < n && st <= 1; k++) {
            st = couple();
            for (j = 0; j < 2 && st <= 1; j++) st = do_step(&slots[order[j]], k * h, h);
        }
        printf("time %d %.1f\n", st, (now_ns() - t0) / n);
        return st;
    } else if (!strcmp(c, "timestep")) {
        /* ns per SetReal(held inputs) + DoStep pair */
        int n = atoi(argv[1]), nv = argc - 4;
        double h = parse_real(argv[2]), vals[MAXV], t0;
        unsigned vr[MAXV];
        for (k = 0; k < nv; k++) vr[k] = (unsigned)atoi(argv[4 + k]);
        st = get_reals(s, vr, nv, vals);
        t0 = now_ns();
        for (k = 0; k < n && st <= 1; k++) {
            st = set_reals(s, vr, nv, vals);
            if (st <= 1) st = do_step(s, k * h, h);
        }
        printf("timestep %d %.1f\n", st, (now_ns() - t0) / n);
        return st;
    } else {
        printf("unknown command %s\n", c);
        exit(3);
    }
    printf("%s %d\n", c, st);
    return st;
}

int main(int argc, char **argv) {
    static char line[1 << 16];
    FILE *f = argc > 1 ? fopen(argv[1], "r") : stdin;
    if (!f) {
        printf("cannot open %s\n", argv[1]);
        return 3;
    }
    while (fgets(line, sizeof line, f)) {
        char *words[4 * MAXV + 8];
        int n = 0;
        char *p = strchr(line, '#');
        if (p) *p = 0;
        for (p = strtok(line, " \t\r\n"); p && n < (int)(sizeof words / sizeof *words);
             p = strtok(NULL, " \t\r\n"))
            words[n++] = p;
        if (n == 0) continue;
        run_line(n, words);
        fflush(stdout);
    }
    return 0;
}
