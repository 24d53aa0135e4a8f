/* A minimal C host for valgrind: load an FMU binary, run instantiate / run / FMU state
 * round trip / free cycles, unload. Any leak or invalid access fails the run under
 * valgrind --error-exitcode. Usage: leakcheck <so> <guid> <input vr> <cycles> */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

typedef void *fmi2Component;
typedef void (*logger_t)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    logger_t logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, int);
    void *componentEnvironment;
} callbacks_t;

static int messages = 0;
static void logger(void *env, const char *name, int status, const char *cat, const char *fmt, ...) {
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    (void)env; (void)name; (void)status; (void)cat;
    messages++;
}

#define LOAD(name, ret, args) ret(*name) args = (ret(*) args)dlsym(lib, #name); \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }

int main(int argc, char **argv) {
    if (argc != 5) return 2;
    unsigned int vr = (unsigned int)atoi(argv[3]);
    int cycles = atoi(argv[4]);
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    LOAD(fmi2Instantiate, fmi2Component, (const char *, int, const char *, const char *, const callbacks_t *, int, int));
    LOAD(fmi2FreeInstance, void, (fmi2Component));
    LOAD(fmi2SetupExperiment, int, (fmi2Component, int, double, double, int, double));
    LOAD(fmi2EnterInitializationMode, int, (fmi2Component));
    LOAD(fmi2ExitInitializationMode, int, (fmi2Component));
    LOAD(fmi2SetReal, int, (fmi2Component, const unsigned int *, size_t, const double *));
    LOAD(fmi2GetReal, int, (fmi2Component, const unsigned int *, size_t, double *));
    LOAD(fmi2DoStep, int, (fmi2Component, double, double, int));
    LOAD(fmi2Terminate, int, (fmi2Component));
    LOAD(fmi2GetFMUstate, int, (fmi2Component, void **));
    LOAD(fmi2SetFMUstate, int, (fmi2Component, void *));
    LOAD(fmi2FreeFMUstate, int, (fmi2Component, void **));
    LOAD(fmi2SerializedFMUstateSize, int, (fmi2Component, void *, size_t *));
    LOAD(fmi2SerializeFMUstate, int, (fmi2Component, void *, char *, size_t));
    LOAD(fmi2DeSerializeFMUstate, int, (fmi2Component, const char *, size_t, void **));
    callbacks_t cb = {logger, calloc, free, NULL, NULL};
    int bad = 0;
    for (int k = 0; k < cycles; k++) {
        fmi2Component c = fmi2Instantiate("leak", 1, argv[2], NULL, &cb, 0, 1);
        if (!c) { fprintf(stderr, "instantiate failed\n"); return 3; }
        bad |= fmi2SetupExperiment(c, 0, 0.0, 0.0, 1, 1.0);
        bad |= fmi2EnterInitializationMode(c);
        bad |= fmi2ExitInitializationMode(c);
        for (int i = 0; i < 50; i++) {
            double u = 0.5 + 0.01 * i, y;
            unsigned int out = 0;
            bad |= fmi2SetReal(c, &vr, 1, &u);
            bad |= fmi2GetReal(c, &out, 1, &y);
            bad |= fmi2DoStep(c, i * 1e-3, 1e-3, 1);
        }
        void *s = NULL, *s2 = NULL, *forgotten = NULL;
        size_t n = 0;
        bad |= fmi2GetFMUstate(c, &s);
        bad |= fmi2SerializedFMUstateSize(c, s, &n);
        char *buf = malloc(n);
        bad |= fmi2SerializeFMUstate(c, s, buf, n);
        bad |= fmi2DeSerializeFMUstate(c, buf, n, &s2);
        bad |= fmi2SetFMUstate(c, s2);
        /* refused calls must not leak either */
        fmi2DeSerializeFMUstate(c, buf, n / 2, &forgotten);
        unsigned int nope = 99999;
        double v;
        fmi2GetReal(c, &nope, 1, &v);
        free(buf);
        bad |= fmi2FreeFMUstate(c, &s);
        bad |= fmi2GetFMUstate(c, &forgotten); /* released by fmi2FreeInstance */
        bad |= fmi2Terminate(c);
        fmi2FreeInstance(c);
    }
    dlclose(lib);
    printf("cycles %d, status bits %d, messages %d\n", cycles, bad, messages);
    return bad ? 4 : 0;
}
