/*
 * A minimal win64 FMI host for tests/test_win64_binary.py, run under Wine: loads a Python FMU's
 * binaries/win64/<id>.dll and calls what works without a CPython.
 *
 *   host.exe <dll> <resource URI> [PYTHONHOME ...]
 *
 * Prints the version and types platform, tries fmi2Instantiate for model exchange, then for
 * co-simulation once as started and once with each PYTHONHOME given (set in this process, where
 * the DLL reads it), and calls fmi2DoStep / fmi2FreeInstance on NULL. Every logger message is
 * printed as "LOG <status> <category> <text>"; every answer as "<what> <answer>".
 */
#include <stdarg.h>
#include <stdio.h>
#include <windows.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    char text[4096];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    printf("LOG %d %s %s\n", (int)status, category, text);
}

#define GET(type, name) type name = (type)(void (*)(void))GetProcAddress(dll, #name)

int main(int argc, char **argv)
{
    if (argc < 3) {
        fprintf(stderr, "usage: %s <dll> <resource URI> [PYTHONHOME ...]\n", argv[0]);
        return 2;
    }
    HMODULE dll = LoadLibraryA(argv[1]);
    if (dll == NULL) {
        printf("LoadLibrary failed: %lu\n", (unsigned long)GetLastError());
        return 1;
    }
    GET(fmi2GetVersionTYPE *, fmi2GetVersion);
    GET(fmi2GetTypesPlatformTYPE *, fmi2GetTypesPlatform);
    GET(fmi2InstantiateTYPE *, fmi2Instantiate);
    GET(fmi2DoStepTYPE *, fmi2DoStep);
    GET(fmi2FreeInstanceTYPE *, fmi2FreeInstance);
    if (!fmi2GetVersion || !fmi2GetTypesPlatform || !fmi2Instantiate || !fmi2DoStep || !fmi2FreeInstance) {
        printf("missing an fmi2 function\n");
        return 1;
    }
    fmi2CallbackFunctions callbacks = {logger, NULL, NULL, NULL, NULL};
    printf("VERSION %s\n", fmi2GetVersion());
    printf("PLATFORM %s\n", fmi2GetTypesPlatform());
    fflush(stdout);
    fmi2Component c = fmi2Instantiate("me", fmi2ModelExchange, "{guid}", argv[2], &callbacks, fmi2False, fmi2False);
    printf("ME %s\n", c == NULL ? "NULL" : "instance");
    for (int i = 2; i < argc; i++) {
        if (i > 2)
            SetEnvironmentVariableA("PYTHONHOME", argv[i]);
        fflush(stdout);
        c = fmi2Instantiate("cs", fmi2CoSimulation, "{guid}", argv[2], &callbacks, fmi2False, fmi2False);
        printf("CS %s\n", c == NULL ? "NULL" : "instance");
    }
    printf("DOSTEP %d\n", (int)fmi2DoStep(NULL, 0.0, 0.1, fmi2True));
    fmi2FreeInstance(NULL);
    printf("DONE\n");
    return 0;
}
