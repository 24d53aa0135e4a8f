/* FMI 2.0's logger callback (fmi2CallbackLogger) is variadic, and stable Rust cannot define a
 * variadic function: this one formats the FMU's message and hands the text to the sink that the
 * host put behind componentEnvironment (cosim/src/fmu.rs). */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

typedef struct {
    void (*sink)(int status, const char *category, const char *text);
} heli_cosim_log_sink;

void heli_cosim_logger(void *env, const char *instance, int status, const char *category,
                       const char *message, ...) {
    const heli_cosim_log_sink *s = (const heli_cosim_log_sink *)env;
    va_list args;
    int n;
    char *text;
    (void)instance;
    if (s == NULL || s->sink == NULL || message == NULL) {
        return;
    }
    va_start(args, message);
    n = vsnprintf(NULL, 0, message, args);
    va_end(args);
    if (n < 0) {
        /* Not a valid format: the text as given says more than nothing. */
        s->sink(status, category, message);
        return;
    }
    text = malloc((size_t)n + 1);
    if (text == NULL) {
        s->sink(status, category, message);
        return;
    }
    va_start(args, message);
    vsnprintf(text, (size_t)n + 1, message, args);
    va_end(args);
    s->sink(status, category, text);
    free(text);
}
