/* railgreen's generic FMI 2.0 plumbing (see rg_fmi2.h). */
#include "rg_fmi2.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

const rg_variable *rg_variable_of(const rg_variable *table, unsigned count, fmi2ValueReference vr, rg_kind kind,
                                  int set, char why[RG_MESSAGE_SIZE])
{
    if (vr >= count || table[vr].kind != kind) {
        snprintf(why, RG_MESSAGE_SIZE, "value reference %u is not a %s variable of this FMU", vr,
                 kind == RG_REAL ? "Real" : "Boolean");
        return NULL;
    }
    if (set && table[vr].causality == RG_OUTPUT) {
        snprintf(why, RG_MESSAGE_SIZE, "%s is an output and cannot be set", table[vr].name);
        return NULL;
    }
    return &table[vr];
}

fmi2Status rg_check_categories(size_t n, const fmi2String categories[], char why[RG_MESSAGE_SIZE])
{
    static const char *known[] = {"logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
                                  "logAll"};
    for (size_t i = 0; i < n; i++) {
        int found = 0;
        for (size_t k = 0; k < sizeof known / sizeof known[0]; k++) {
            found |= categories[i] != NULL && strcmp(categories[i], known[k]) == 0;
        }
        if (!found) {
            snprintf(why, RG_MESSAGE_SIZE, "unknown log category %s", categories[i] ? categories[i] : "(null)");
            return fmi2Error;
        }
    }
    return fmi2OK;
}

void rg_log(const fmi2CallbackFunctions *callbacks, const char *instance, fmi2Status status, const char *format, ...)
{
    static const char *categories[] = {"logStatusOK", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                       "logStatusFatal", "logStatusPending"};
    if (callbacks == NULL || callbacks->logger == NULL) {
        return;
    }
    char message[2 * RG_MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    const char *category = (unsigned)status < sizeof categories / sizeof categories[0] ? categories[status] : "logAll";
    callbacks->logger(callbacks->componentEnvironment, instance, status, category, "%s", message);
}

/* Folder of a file: URI (file:///a/b, file:/a/b, file://localhost/a/b; %XX decoded) into `out`; on Windows
 * a drive letter after the slash starts the path (file:///C:/a/b -> C:/a/b). */
int rg_resource_folder(const char *uri, char *out, size_t size)
{
    const char *path = uri;
    if (strncmp(path, "file://localhost/", 17) == 0) {
        path += 16;
    } else if (strncmp(path, "file:///", 8) == 0) {
        path += 7;
    } else if (strncmp(path, "file:/", 6) == 0) {
        path += 5;
    } else if (strncmp(path, "file:", 5) == 0) {
        return -1;
    }
    size_t n = 0;
    for (; *path != '\0' && n + 1 < size; path++) {
        unsigned int byte;
        if (path[0] == '%' && sscanf(path + 1, "%2x", &byte) == 1) {
            out[n++] = (char)byte;
            path += 2;
        } else {
            out[n++] = *path;
        }
    }
    if (*path != '\0') {
        return -1;
    }
    while (n > 0 && out[n - 1] == '/') {
        n--;
    }
    out[n] = '\0';
#if defined(_WIN32)
    /* file:///C:/a/b names the folder C:/a/b on Windows (RFC 8089, a DOS path) */
    if (n >= 3 && out[0] == '/' && ((out[1] | 0x20) >= 'a' && (out[1] | 0x20) <= 'z') && out[2] == ':' &&
        (out[3] == '/' || out[3] == '\\' || out[3] == '\0')) {
        memmove(out, out + 1, n);
    }
#endif
    return 0;
}
