/*
 * The project's FMI 2.0 co-simulation binary for its Python slaves: binaries/linux64/<id>.so and
 * binaries/win64/<id>.dll, both compiled from this file.
 *
 * It replaces pythonfmu 0.7's C++ binary and keeps pythonfmu's Python side: the FMU's script and
 * packages in resources/, the script's module name in resources/slavemodule.txt, an Fmi2Slave
 * subclass in that module. This file only moves calls and values between the host and the
 * Python half, fmu_common/fmi2.py (class Component), which implements the FMI state machine and
 * decides every status; each call here:
 *
 *   takes the GIL -> calls one Component method -> converts its answer -> hands every queued
 *   message to the host's logger (as "%s", so a '%' in a message is text) -> releases the GIL.
 *
 * The interpreter: in a Python host (FMPy, libcosimpy, our master) the FMU runs in the host's
 * interpreter. In a host without Python the first fmi2Instantiate starts one (PYTHONPATH and
 * PYTHONHOME are honoured) and it is never finalized: Python's objects stay valid until the
 * process ends, so nothing runs after the extension libraries (casadi) were torn down.
 *
 * Linux: linked to libpython (the one of the Python that built it; no LD_PRELOAD), makes libpython's
 * symbols global for the extension modules Python loads, and is never unloaded (-z nodelete), so
 * libpython and every PyObject it holds outlive any fmi2FreeInstance / dlclose order.
 *
 * Windows: no Python headers and no link to a pythonXY.dll. The first fmi2Instantiate finds the
 * CPython of the version the FMU was built for (FMI2_PYTHON_MAJOR/MINOR, set by the build): the
 * host's own python3XY.dll if it is loaded, else %PYTHONHOME%\python3XY.dll, else python3XY.dll on
 * the DLL search path; it resolves the C-API functions below with GetProcAddress and pins itself
 * in memory (the -z nodelete of Windows). Without a usable CPython fmi2Instantiate answers NULL
 * and logs what it looked for.
 *
 * Only functions are used, no macro that reaches into CPython's structs (Py_IncRef, not Py_INCREF;
 * PyList_Size, not PyList_GET_SIZE), so the one list PYTHON_API below is the whole C API this file
 * needs; on Linux the compiler checks every prototype in it against Python.h.
 *
 * Built by cosim/fmus/binary.py (python -m cosim.build), with the FMI 2.0 headers that FMPy ships.
 */
#ifdef _WIN32
#include <windows.h>

/* The few CPython types this file names, as CPython declares them (opaque where it only passes them). */
typedef struct _object PyObject;
typedef struct _typeobject PyTypeObject;
typedef struct _ts PyThreadState;
typedef intptr_t Py_ssize_t;
typedef enum { PyGILState_LOCKED, PyGILState_UNLOCKED } PyGILState_STATE;
#define Py_file_input 257
#define Py_TPFLAGS_LONG_SUBCLASS (1UL << 24)
#define Py_TPFLAGS_LIST_SUBCLASS (1UL << 25)
#define Py_TPFLAGS_TUPLE_SUBCLASS (1UL << 26)
#define Py_TPFLAGS_BYTES_SUBCLASS (1UL << 27)
#define Py_TPFLAGS_DICT_SUBCLASS (1UL << 29)
#define PY_MAJOR_VERSION FMI2_PYTHON_MAJOR
#define PY_MINOR_VERSION FMI2_PYTHON_MINOR
#else
#include <Python.h>   /* first: it sets the feature macros (dladdr) */
#include <dlfcn.h>
#include <pthread.h>
#endif

#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#if PY_MAJOR_VERSION > 3 || PY_MINOR_VERSION >= 13
#define PY_IS_FINALIZING Py_IsFinalizing
#else
#define PY_IS_FINALIZING _Py_IsFinalizing   /* exported under this name up to 3.12 */
#endif

/* Every C-API function this file calls: (return type, name, parameters). PyObject_CallMethod is
 * given no '#' format (its lengths would be int, not Py_ssize_t, in the 3.11 export). */
#define PYTHON_API(F)                                                                          \
    F(int, Py_IsInitialized, (void))                                                           \
    F(void, Py_InitializeEx, (int))                                                            \
    F(int, PY_IS_FINALIZING, (void))                                                           \
    F(const char *, Py_GetVersion, (void))                                                     \
    F(PyThreadState *, PyEval_SaveThread, (void))                                              \
    F(PyGILState_STATE, PyGILState_Ensure, (void))                                             \
    F(void, PyGILState_Release, (PyGILState_STATE))                                            \
    F(void, Py_IncRef, (PyObject *))                                                           \
    F(void, Py_DecRef, (PyObject *))                                                           \
    F(PyObject *, PyObject_Type, (PyObject *))                                                 \
    F(unsigned long, PyType_GetFlags, (PyTypeObject *))                                        \
    F(PyObject *, PyObject_GetAttrString, (PyObject *, const char *))                          \
    F(PyObject *, PyObject_CallMethod, (PyObject *, const char *, const char *, ...))          \
    F(PyObject *, PyObject_CallFunctionObjArgs, (PyObject *, ...))                             \
    F(PyObject *, PyObject_Str, (PyObject *))                                                  \
    F(int, PyObject_IsTrue, (PyObject *))                                                      \
    F(PyObject *, PyErr_Occurred, (void))                                                      \
    F(void, PyErr_Clear, (void))                                                               \
    F(void, PyErr_Fetch, (PyObject **, PyObject **, PyObject **))                              \
    F(PyObject *, PyErr_NoMemory, (void))                                                      \
    F(void, PyErr_SetString, (PyObject *, const char *))                                       \
    F(PyObject *, PyImport_ImportModule, (const char *))                                       \
    F(PyObject *, Py_CompileString, (const char *, const char *, int))                         \
    F(PyObject *, PyEval_EvalCode, (PyObject *, PyObject *, PyObject *))                       \
    F(PyObject *, PyEval_GetBuiltins, (void))                                                  \
    F(PyObject *, PyDict_New, (void))                                                          \
    F(int, PyDict_SetItemString, (PyObject *, const char *, PyObject *))                       \
    F(PyObject *, PyDict_GetItemString, (PyObject *, const char *))                            \
    F(PyObject *, PyList_New, (Py_ssize_t))                                                    \
    F(Py_ssize_t, PyList_Size, (PyObject *))                                                   \
    F(PyObject *, PyList_GetItem, (PyObject *, Py_ssize_t))                                    \
    F(int, PyList_SetSlice, (PyObject *, Py_ssize_t, Py_ssize_t, PyObject *))                  \
    F(PyObject *, PyTuple_New, (Py_ssize_t))                                                   \
    F(Py_ssize_t, PyTuple_Size, (PyObject *))                                                  \
    F(PyObject *, PyTuple_GetItem, (PyObject *, Py_ssize_t))                                   \
    F(int, PyTuple_SetItem, (PyObject *, Py_ssize_t, PyObject *))                              \
    F(PyObject *, PyBytes_FromStringAndSize, (const char *, Py_ssize_t))                       \
    F(char *, PyBytes_AsString, (PyObject *))                                                  \
    F(Py_ssize_t, PyBytes_Size, (PyObject *))                                                  \
    F(PyObject *, PyUnicode_FromString, (const char *))                                        \
    F(PyObject *, PyUnicode_DecodeUTF8, (const char *, Py_ssize_t, const char *))              \
    F(PyObject *, PyUnicode_DecodeFSDefault, (const char *))                                   \
    F(const char *, PyUnicode_AsUTF8AndSize, (PyObject *, Py_ssize_t *))                       \
    F(PyObject *, PyLong_FromLong, (long))                                                     \
    F(PyObject *, PyLong_FromUnsignedLong, (unsigned long))                                    \
    F(long, PyLong_AsLong, (PyObject *))                                                       \
    F(PyObject *, PyFloat_FromDouble, (double))                                                \
    F(double, PyFloat_AsDouble, (PyObject *))                                                  \
    F(PyObject *, PyBool_FromLong, (long))
/* and two data exports: None (_Py_NoneStruct) and PyExc_ImportError */

#define STR_(x) #x
#define STR(x) STR_(x)

typedef struct {
    PyObject *component;           /* fmu_common.fmi2.Component */
    PyObject *messages;            /* its list of (status, category, text), emptied after each call */
    PyObject *strings;             /* the last fmi2GetString answer, kept alive for the host */
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char *name;
} Instance;

/* ------------------------------------------------------------------ the platform: finding and starting Python */
#ifdef _WIN32
#define PYTHON_DLL "python" STR(PY_MAJOR_VERSION) STR(PY_MINOR_VERSION) ".dll"
#define DECLARE(ret, name, params) static ret(*name) params;
PYTHON_API(DECLARE)
static PyObject *Py_None_;
static PyObject **PyExc_ImportError_;
#define Py_None Py_None_
#define PyExc_ImportError (*PyExc_ImportError_)

static int python_found = 0;                  /* the functions above are resolved (under start_lock) */
static SRWLOCK start_lock = SRWLOCK_INIT;
#define LOCK() AcquireSRWLockExclusive(&start_lock)
#define UNLOCK() ReleaseSRWLockExclusive(&start_lock)

static int is_file(const char *path)
{
    DWORD a = GetFileAttributesA(path);
    return a != INVALID_FILE_ATTRIBUTES && !(a & FILE_ATTRIBUTE_DIRECTORY);
}

/* Find (a Python host's) or load python3XY.dll and resolve the C API: 1, or 0 with the reason in `why`. */
static int find_python(char *why, size_t n)
{
    char home[MAX_PATH] = "", path[MAX_PATH + 32] = "";
    HMODULE dll;
    int loaded = 0;
    if (python_found)
        return 1;
    dll = GetModuleHandleA(PYTHON_DLL);
    if (dll == NULL) {
        /* Another CPython in this process: its interpreter and ours must not mix. */
        for (int minor = 0; minor < 40; minor++) {
            char other[32];
            snprintf(other, sizeof other, "python3%d.dll", minor);
            if (minor != PY_MINOR_VERSION && GetModuleHandleA(other) != NULL) {
                snprintf(why, n, "fmi2Instantiate: this FMU's binary was built for CPython %d.%d (%s); this process "
                         "runs another CPython (%s)", PY_MAJOR_VERSION, PY_MINOR_VERSION, PYTHON_DLL, other);
                return 0;
            }
        }
        DWORD k = GetEnvironmentVariableA("PYTHONHOME", home, sizeof home);
        if (k == 0 || k >= sizeof home)
            home[0] = '\0';
        DWORD home_error = 0;
        if (home[0] != '\0') {
            snprintf(path, sizeof path, "%s\\%s", home, PYTHON_DLL);
            /* the altered search path finds the DLL's own dependencies (vcruntime140.dll) beside it */
            dll = LoadLibraryExA(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
            home_error = dll == NULL ? GetLastError() : 0;
        }
        if (dll == NULL)
            dll = LoadLibraryA(PYTHON_DLL);     /* the host's folder, the system folders, PATH */
        if (dll == NULL) {
            char where[MAX_PATH + 64] = "PYTHONHOME is not set";
            if (home[0] != '\0')
                snprintf(where, sizeof where, "PYTHONHOME's %s did not load (error %lu)", path, (unsigned long)home_error);
            snprintf(why, n, "fmi2Instantiate: no CPython %d.%d (64-bit) found: %s is not loaded in this process, %s, "
                     "and it is not on the DLL search path (error %lu). This FMU needs a CPython %d.%d x64 with numpy "
                     "(scipy and casadi for FTMPC): set PYTHONHOME to its folder or put that folder on PATH",
                     PY_MAJOR_VERSION, PY_MINOR_VERSION, PYTHON_DLL, where, (unsigned long)GetLastError(),
                     PY_MAJOR_VERSION, PY_MINOR_VERSION);
            return 0;
        }
        loaded = 1;
    }
    if (GetModuleFileNameA(dll, path, sizeof path) == 0)
        snprintf(path, sizeof path, "%s", PYTHON_DLL);
    const char *missing = NULL;
#define RESOLVE(ret, name, params)                                                             \
    if (missing == NULL && (name = (ret(*) params)(void (*)(void))GetProcAddress(dll, STR(name))) == NULL) \
        missing = STR(name);
    PYTHON_API(RESOLVE)
    if (missing == NULL && (Py_None_ = (PyObject *)(void *)GetProcAddress(dll, "_Py_NoneStruct")) == NULL)
        missing = "_Py_NoneStruct";
    if (missing == NULL && (PyExc_ImportError_ = (PyObject **)(void *)GetProcAddress(dll, "PyExc_ImportError")) == NULL)
        missing = "PyExc_ImportError";
    if (missing != NULL) {
        snprintf(why, n, "fmi2Instantiate: %s is not a usable CPython %d.%d: it exports no %s", path,
                 PY_MAJOR_VERSION, PY_MINOR_VERSION, missing);
        if (loaded)
            FreeLibrary(dll);
        return 0;
    }
    /* Py_InitializeEx aborts the process when it finds no standard library: look for it first,
     * where CPython does (PYTHONHOME, else the DLL's folder; Lib\os.py, or the embeddable zip). */
    if (!Py_IsInitialized()) {
        char folder[MAX_PATH], landmark[MAX_PATH + 32], zip[MAX_PATH + 32];
        snprintf(folder, sizeof folder, "%s", path);
        char *slash = strrchr(folder, '\\');
        if (slash != NULL)
            *slash = '\0';
        snprintf(landmark, sizeof landmark, "%s\\Lib\\os.py", home[0] != '\0' ? home : folder);
        snprintf(zip, sizeof zip, "%s\\python%d%d.zip", folder, PY_MAJOR_VERSION, PY_MINOR_VERSION);
        if (!is_file(landmark) && !is_file(zip)) {
            snprintf(why, n, "fmi2Instantiate: found %s but not its standard library (%s or %s): set PYTHONHOME to "
                     "the folder of that CPython", path, landmark, zip);
            if (loaded)
                FreeLibrary(dll);
            return 0;
        }
    }
    HMODULE self;   /* never unloaded while Python objects it made may live */
    GetModuleHandleExA(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_PIN,
                       (LPCSTR)(void *)&find_python, &self);
    python_found = 1;
    return 1;
}

/* Start the interpreter: the legacy configuration of Py_InitializeEx, which leaves the host's signal
 * handlers and its C stdio (no binary mode, no setvbuf) alone, like the PyConfig of the Linux build. */
static int start_interpreter(char *why, size_t n)
{
    Py_InitializeEx(0);
    if (Py_IsInitialized())
        return 1;
    snprintf(why, n, "fmi2Instantiate: could not start the Python interpreter (set PYTHONHOME to the CPython %d.%d "
             "this FMU was built for)", PY_MAJOR_VERSION, PY_MINOR_VERSION);
    return 0;
}

/* "/C:/x" of a file URI is the path "C:/x" */
static const char *local_path(const char *p)
{
    return p[0] == '/' && isalpha((unsigned char)p[1]) && p[2] == ':' ? p + 1 : NULL;
}

#else /* Linux */
#define CHECK(ret, name, params) static ret(*const check_##name) params __attribute__((unused)) = name;
PYTHON_API(CHECK)   /* the prototypes above are Python.h's */

static const int python_found = 1;
static pthread_mutex_t start_lock = PTHREAD_MUTEX_INITIALIZER;
#define LOCK() pthread_mutex_lock(&start_lock)
#define UNLOCK() pthread_mutex_unlock(&start_lock)

static int find_python(char *why, size_t n) { return 1; }   /* linked */

static int start_interpreter(char *why, size_t n)
{
    Dl_info info;
    /* extension modules (numpy, casadi) resolve the C API in the global scope */
    if (dladdr((void *)&Py_Initialize, &info) && info.dli_fname != NULL)
        dlopen(info.dli_fname, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD | RTLD_NODELETE);
    PyConfig config;
    PyConfig_InitPythonConfig(&config);
    config.install_signal_handlers = 0;   /* the host's signals stay the host's */
    config.configure_c_stdio = 0;         /* and its C stdio: with PYTHONUNBUFFERED set, Python's setvbuf
                                             would drop what the host's stdin had buffered from a pipe */
    PyStatus status = Py_InitializeFromConfig(&config);
    PyConfig_Clear(&config);
    if (!PyStatus_Exception(status))
        return 1;
    snprintf(why, n, "could not start the Python interpreter (set PYTHONHOME to the Python that built this FMU)");
    return 0;
}

static const char *local_path(const char *p) { return p[0] == '/' ? p : NULL; }
#endif

/* ------------------------------------------------------------------ helpers over the C API */
static int is_a(PyObject *o, unsigned long flag)   /* PyTuple_Check and its kin, as functions */
{
    PyObject *type = o != NULL ? PyObject_Type(o) : NULL;
    int yes = type != NULL && (PyType_GetFlags((PyTypeObject *)type) & flag) != 0;
    Py_DecRef(type);
    return yes;
}

static const char *utf8(PyObject *o) { return PyUnicode_AsUTF8AndSize(o, NULL); }

static PyObject *none(void)   /* a new reference to None */
{
    Py_IncRef(Py_None);
    return Py_None;
}

/* PyTuple_SetItem of a new `item`; a NULL item (out of memory) drops the tuple, so no half-made
 * tuple reaches Python. */
static void put(PyObject **tuple, size_t i, PyObject *item)
{
    if (*tuple == NULL) {
        Py_DecRef(item);
    } else if (item == NULL || PyTuple_SetItem(*tuple, (Py_ssize_t)i, item) != 0) {
        Py_DecRef(*tuple);
        *tuple = NULL;
    }
}

/* ------------------------------------------------------------------ logging */
static void say(const Instance *c, fmi2Status status, const char *text)
{
    if (c->logger != NULL)
        c->logger(c->env, c->name, status, status >= fmi2Error ? "logStatusError" : "logAll", "%s", text);
}

static void drain(Instance *c)
{
    Py_ssize_t i, n = PyList_Size(c->messages);
    for (i = 0; i < n; i++) {
        PyObject *m = PyList_GetItem(c->messages, i);
        if (!is_a(m, Py_TPFLAGS_TUPLE_SUBCLASS) || PyTuple_Size(m) != 3)
            continue;
        long status = PyLong_AsLong(PyTuple_GetItem(m, 0));
        const char *category = utf8(PyTuple_GetItem(m, 1));
        const char *text = utf8(PyTuple_GetItem(m, 2));
        if (PyErr_Occurred() || category == NULL || text == NULL) {
            PyErr_Clear();
            continue;
        }
        if (c->logger != NULL)
            c->logger(c->env, c->name, (fmi2Status)status, category, "%s", text);
    }
    if (n > 0)
        PyList_SetSlice(c->messages, 0, n, NULL);
}

/* The pending Python exception as a message (a defect of the Python half: it answers statuses itself). */
static void say_exception(const Instance *c, const char *what)
{
    PyObject *type, *value, *trace, *text = NULL, *kind = NULL;
    char buffer[1024];
    PyErr_Fetch(&type, &value, &trace);
    if (value != NULL)
        text = PyObject_Str(value);
    if (type != NULL)
        kind = PyObject_GetAttrString(type, "__name__");
    const char *s = text != NULL ? utf8(text) : NULL;
    const char *k = kind != NULL ? utf8(kind) : NULL;
    snprintf(buffer, sizeof buffer, "%s failed: %s: %s", what, k != NULL ? k : "error", s != NULL ? s : "(no text)");
    PyErr_Clear();
    Py_DecRef(kind);
    Py_DecRef(text);
    Py_DecRef(type);
    Py_DecRef(value);
    Py_DecRef(trace);
    say(c, fmi2Error, buffer);
}

/* ------------------------------------------------------------------ the interpreter */
static int python_alive(void)
{
    return python_found && Py_IsInitialized() && !PY_IS_FINALIZING();
}

/* Find Python and start it if the host has none: 1, or 0 with the reason in `why`. */
static int start_python(char *why, size_t n)
{
    LOCK();
    int ok = find_python(why, n);
    if (ok && !Py_IsInitialized()) {
        ok = start_interpreter(why, n);
        if (ok)
            PyEval_SaveThread();              /* every call takes the GIL itself */
    }
    UNLOCK();
    return ok;
}

/* "file:///a%20b/resources" -> "/a b/resources" (malloc'd), NULL if not a local file URI. */
static char *uri_to_path(const char *uri)
{
    const char *p = uri;
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0)
            p += 9;
    } else if (strncmp(p, "file:", 5) == 0) {
        p += 5;
    }
    if ((p = local_path(p)) == NULL)
        return NULL;
    char *out = malloc(strlen(p) + 1), *q = out;
    if (out == NULL)
        return NULL;
    for (; *p; p++) {
        unsigned int byte;
        if (p[0] == '%' && p[1] && p[2] && sscanf(p + 1, "%2x", &byte) == 1) {
            *q++ = (char)byte;
            p += 2;
        } else {
            *q++ = *p;
        }
    }
    while (q > out + 1 && q[-1] == '/')
        q--;
    *q = '\0';
    return out;
}

/* ------------------------------------------------------------------ the bundled code */
static PyObject *bundle_load = NULL;   /* load() of this binary's FMU's fmu_common/bundle.py, run once */

/* fmu_common.bundle.load of the FMU whose resources folder is `resources` (borrowed; NULL with a Python
 * error set). The file is executed from the FMU, not imported: the host's own modules and sys.path are
 * left alone, and the FMU's packages are imported under a private name (see fmu_common/bundle.py).
 * Called with the GIL held, which guards the static. */
static PyObject *bundle_loader(const char *resources)
{
    if (bundle_load != NULL)
        return bundle_load;
    static const char tail[] = "/fmu_common/bundle.py";
    size_t n = strlen(resources);
    char *file = malloc(n + sizeof tail);
    PyObject *source = NULL, *code = NULL, *globals = NULL, *io = NULL, *name = NULL;
    if (file == NULL)
        return PyErr_NoMemory();
    memcpy(file, resources, n);
    memcpy(file + n, tail, sizeof tail);
    io = PyImport_ImportModule("io");
    if (io != NULL)
        source = PyObject_CallMethod(io, "open_code", "s", file);
    if (source != NULL) {
        PyObject *bytes = PyObject_CallMethod(source, "read", NULL);
        PyObject *closed = PyObject_CallMethod(source, "close", NULL);
        Py_DecRef(closed);
        Py_DecRef(source);
        source = bytes;
    }
    if (source != NULL && is_a(source, Py_TPFLAGS_BYTES_SUBCLASS))
        code = Py_CompileString(PyBytes_AsString(source), file, Py_file_input);
    globals = code != NULL ? PyDict_New() : NULL;
    name = globals != NULL ? PyUnicode_FromString("_auvfmu_bundle_loader") : NULL;
    if (name != NULL && PyDict_SetItemString(globals, "__builtins__", PyEval_GetBuiltins()) == 0 &&
        PyDict_SetItemString(globals, "__name__", name) == 0) {
        PyObject *done = PyEval_EvalCode(code, globals, globals);
        if (done != NULL) {
            bundle_load = PyDict_GetItemString(globals, "load");   /* borrowed from globals, which is kept */
            if (bundle_load == NULL)
                PyErr_SetString(PyExc_ImportError, "fmu_common/bundle.py defines no load()");
            else
                Py_IncRef(bundle_load);
        }
        Py_DecRef(done);
    }
    Py_DecRef(name);
    Py_DecRef(globals);
    Py_DecRef(code);
    Py_DecRef(source);
    Py_DecRef(io);
    free(file);
    return bundle_load;
}

/* ------------------------------------------------------------------ calls into the Component */
#define BEGIN(c, fallback)                                                    \
    Instance *c = (Instance *)component;                                      \
    if (c == NULL || !python_alive())                                         \
        return fallback;                                                      \
    PyGILState_STATE gil_ = PyGILState_Ensure();
#define END(c, value)                                                         \
    drain(c);                                                                 \
    PyGILState_Release(gil_);                                                 \
    return value;
/* a value array the host passed as NULL (with a non-zero count) is refused, not dereferenced */
#define ARRAYS(c, what, vr, value, nvr)                                       \
    if ((nvr) > 0 && ((vr) == NULL || (value) == NULL)) {                     \
        say(c, fmi2Error, what ": a NULL array");                            \
        END(c, fmi2Error)                                                     \
    }

/* The status a Component method answered (an int), or fmi2Error with the reason logged. */
static fmi2Status status_of(Instance *c, PyObject *answer, const char *what)
{
    fmi2Status status = fmi2Error;
    if (answer == NULL)
        say_exception(c, what);
    else if (is_a(answer, Py_TPFLAGS_LONG_SUBCLASS))
        status = (fmi2Status)PyLong_AsLong(answer);
    else
        say(c, fmi2Error, "the FMU's Python half answered no status");
    Py_DecRef(answer);
    return status;
}

static PyObject *refs_tuple(const fmi2ValueReference vr[], size_t n)
{
    PyObject *t = PyTuple_New((Py_ssize_t)n);
    for (size_t i = 0; t != NULL && i < n; i++)
        put(&t, i, PyLong_FromUnsignedLong(vr[i]));
    return t;
}

/* Call method `name`(vr tuple, values tuple) for a setter. */
static fmi2Status set_values(Instance *c, const char *name, const fmi2ValueReference vr[], size_t n, PyObject *values)
{
    PyObject *refs = refs_tuple(vr, n);
    PyObject *answer = (refs != NULL && values != NULL) ? PyObject_CallMethod(c->component, name, "OO", refs, values) : NULL;
    Py_DecRef(refs);
    Py_DecRef(values);
    return status_of(c, answer, name);
}

/* Call getter `name`(vr tuple): a list of n values, or NULL with *status set (and the reason logged). */
static PyObject *get_values(Instance *c, const char *name, const fmi2ValueReference vr[], size_t n, fmi2Status *status)
{
    PyObject *refs = refs_tuple(vr, n);
    PyObject *answer = refs != NULL ? PyObject_CallMethod(c->component, name, "(O)", refs) : NULL;
    Py_DecRef(refs);
    if (answer != NULL && is_a(answer, Py_TPFLAGS_LIST_SUBCLASS) && PyList_Size(answer) == (Py_ssize_t)n) {
        *status = fmi2OK;
        return answer;
    }
    *status = status_of(c, answer, name);
    if (*status < fmi2Discard)
        *status = fmi2Error;    /* a getter's answer without its values is never OK */
    return NULL;
}

/* ------------------------------------------------------------------ inquiry, instantiation */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance probe = {NULL, NULL, NULL, functions != NULL ? functions->logger : NULL,
                      functions != NULL ? functions->componentEnvironment : NULL,
                      (char *)(instanceName != NULL ? instanceName : "?")};
    char *path = NULL;
    if (instanceName == NULL || instanceName[0] == '\0') {
        say(&probe, fmi2Error, "fmi2Instantiate: the instance name is empty");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        say(&probe, fmi2Error, "fmi2Instantiate: this FMU is for co-simulation only (fmuType must be fmi2CoSimulation)");
        return NULL;
    }
    if (fmuResourceLocation == NULL || (path = uri_to_path(fmuResourceLocation)) == NULL) {
        say(&probe, fmi2Error, "fmi2Instantiate: fmuResourceLocation is not a local file URI (file:///...)");
        return NULL;
    }
    char problem[1024];
    if (!start_python(problem, sizeof problem)) {
        say(&probe, fmi2Error, problem);
        free(path);
        return NULL;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    Instance *c = NULL;
    char built[16], running[16];
    snprintf(built, sizeof built, "%d.%d.", PY_MAJOR_VERSION, PY_MINOR_VERSION);
    snprintf(running, sizeof running, "%s", Py_GetVersion());
    if (strncmp(built, running, strlen(built)) != 0) {
        char text[200];
        snprintf(text, sizeof text, "fmi2Instantiate: this FMU's binary was built for CPython %d.%d; this process runs %.20s",
                 PY_MAJOR_VERSION, PY_MINOR_VERSION, running);
        say(&probe, fmi2Error, text);
        goto done;
    }
    PyObject *messages = PyList_New(0);
    PyObject *where = PyUnicode_DecodeFSDefault(path);
    PyObject *module = NULL, *component = NULL, *load = NULL;
    if (messages == NULL || where == NULL)
        goto python_failed;
    if ((load = bundle_loader(path)) == NULL)
        goto python_failed;
    module = PyObject_CallFunctionObjArgs(load, where, NULL);
    if (module == NULL)
        goto python_failed;
    component = PyObject_CallMethod(module, "instantiate", "OsOsii", messages, instanceName, where,
                                    fmuGUID != NULL ? fmuGUID : "", (int)visible, (int)loggingOn);
    probe.messages = messages;
    drain(&probe);
    if (component == NULL)
        goto python_failed;
    c = calloc(1, sizeof *c);
    if (c == NULL)
        goto python_failed;
    c->component = component;
    c->messages = messages;
    c->logger = probe.logger;
    c->env = probe.env;
    c->name = strdup(instanceName);
    component = messages = NULL;
    goto cleanup;
python_failed:
    if (PyErr_Occurred())
        say_exception(&probe, "fmi2Instantiate");
    else
        say(&probe, fmi2Error, "fmi2Instantiate failed (out of memory)");
cleanup:
    Py_DecRef(component);
    Py_DecRef(module);
    Py_DecRef(where);
    Py_DecRef(messages);
done:
    PyGILState_Release(gil);
    free(path);
    return c;
}

void fmi2FreeInstance(fmi2Component component)
{
    Instance *c = (Instance *)component;
    if (c == NULL)
        return;
    if (python_alive()) {
        PyGILState_STATE gil = PyGILState_Ensure();
        PyObject *answer = PyObject_CallMethod(c->component, "free", NULL);
        if (answer == NULL)
            PyErr_Clear();
        Py_DecRef(answer);
        drain(c);
        Py_DecRef(c->component);
        Py_DecRef(c->messages);
        Py_DecRef(c->strings);
        PyGILState_Release(gil);
    }
    free(c->name);
    free(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    BEGIN(c, fmi2Error)
    if (categories == NULL)
        nCategories = 0;
    PyObject *names = PyTuple_New((Py_ssize_t)nCategories);
    for (size_t i = 0; names != NULL && i < nCategories; i++)
        put(&names, i, categories[i] != NULL ? PyUnicode_FromString(categories[i]) : none());
    PyObject *answer = names != NULL ? PyObject_CallMethod(c->component, "set_debug_logging", "iO", (int)loggingOn, names) : NULL;
    Py_DecRef(names);
    fmi2Status status = status_of(c, answer, "fmi2SetDebugLogging");
    END(c, status)
}

/* ------------------------------------------------------------------ life cycle */
fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN(c, fmi2Error)
    fmi2Status status = status_of(c, PyObject_CallMethod(c->component, "setup_experiment", "iddid",
                                                         (int)toleranceDefined, tolerance, startTime,
                                                         (int)stopTimeDefined, stopTime), "fmi2SetupExperiment");
    END(c, status)
}

#define SIMPLE_CALL(fmi_name, method)                                                              \
    fmi2Status fmi_name(fmi2Component component)                                                   \
    {                                                                                              \
        BEGIN(c, fmi2Error)                                                                        \
        fmi2Status status = status_of(c, PyObject_CallMethod(c->component, method, NULL), #fmi_name); \
        END(c, status)                                                                             \
    }

SIMPLE_CALL(fmi2EnterInitializationMode, "enter_initialization_mode")
SIMPLE_CALL(fmi2ExitInitializationMode, "exit_initialization_mode")
SIMPLE_CALL(fmi2Terminate, "terminate")
SIMPLE_CALL(fmi2Reset, "reset")
SIMPLE_CALL(fmi2CancelStep, "cancel_step")

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    BEGIN(c, fmi2Error)
    fmi2Status status = status_of(c, PyObject_CallMethod(c->component, "do_step", "ddi", currentCommunicationPoint,
                                                         communicationStepSize, (int)noSetFMUStatePriorToCurrentPoint),
                                  "fmi2DoStep");
    END(c, status)
}

/* ------------------------------------------------------------------ values */
fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2SetReal", vr, value, nvr)
    PyObject *values = PyTuple_New((Py_ssize_t)nvr);
    for (size_t i = 0; values != NULL && i < nvr; i++)
        put(&values, i, PyFloat_FromDouble(value[i]));
    fmi2Status status = set_values(c, "set_real", vr, nvr, values);
    END(c, status)
}

fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2SetInteger", vr, value, nvr)
    PyObject *values = PyTuple_New((Py_ssize_t)nvr);
    for (size_t i = 0; values != NULL && i < nvr; i++)
        put(&values, i, PyLong_FromLong(value[i]));
    fmi2Status status = set_values(c, "set_integer", vr, nvr, values);
    END(c, status)
}

fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2SetBoolean", vr, value, nvr)
    PyObject *values = PyTuple_New((Py_ssize_t)nvr);
    for (size_t i = 0; values != NULL && i < nvr; i++)
        put(&values, i, PyBool_FromLong(value[i] != fmi2False));
    fmi2Status status = set_values(c, "set_boolean", vr, nvr, values);
    END(c, status)
}

fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2SetString", vr, value, nvr)
    PyObject *values = PyTuple_New((Py_ssize_t)nvr);
    for (size_t i = 0; values != NULL && i < nvr; i++)   /* NULL stays None: the Python half refuses it */
        put(&values, i, value[i] != NULL ? PyUnicode_DecodeUTF8(value[i], (Py_ssize_t)strlen(value[i]), "replace")
                                                     : none());
    fmi2Status status = set_values(c, "set_string", vr, nvr, values);
    END(c, status)
}

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetReal", vr, value, nvr)
    fmi2Status status;
    PyObject *list = get_values(c, "get_real", vr, nvr, &status);
    for (size_t i = 0; list != NULL && i < nvr; i++)
        value[i] = PyFloat_AsDouble(PyList_GetItem(list, i));
    if (list != NULL && PyErr_Occurred()) {
        say_exception(c, "fmi2GetReal");
        status = fmi2Error;
    }
    Py_DecRef(list);
    END(c, status)
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetInteger", vr, value, nvr)
    fmi2Status status;
    PyObject *list = get_values(c, "get_integer", vr, nvr, &status);
    for (size_t i = 0; list != NULL && i < nvr; i++)
        value[i] = (fmi2Integer)PyLong_AsLong(PyList_GetItem(list, i));
    if (list != NULL && PyErr_Occurred()) {
        say_exception(c, "fmi2GetInteger");
        status = fmi2Error;
    }
    Py_DecRef(list);
    END(c, status)
}

fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetBoolean", vr, value, nvr)
    fmi2Status status;
    PyObject *list = get_values(c, "get_boolean", vr, nvr, &status);
    for (size_t i = 0; list != NULL && i < nvr; i++)
        value[i] = PyObject_IsTrue(PyList_GetItem(list, i)) == 1 ? fmi2True : fmi2False;
    Py_DecRef(list);
    END(c, status)
}

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetString", vr, value, nvr)
    fmi2Status status;
    PyObject *list = get_values(c, "get_string", vr, nvr, &status);
    for (size_t i = 0; list != NULL && i < nvr; i++) {
        value[i] = utf8(PyList_GetItem(list, i));   /* valid while `list` lives */
        if (value[i] == NULL) {
            say_exception(c, "fmi2GetString");
            status = fmi2Error;
            break;
        }
    }
    if (list != NULL) {                 /* the strings stay valid until the next fmi2GetString */
        Py_DecRef(c->strings);
        c->strings = list;
    }
    END(c, status)
}

/* ------------------------------------------------------------------ FMU state */
fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate *state)
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetFMUstate", state, state, 1)
    fmi2Status status = fmi2Error;
    PyObject *answer = PyObject_CallMethod(c->component, "get_fmu_state", NULL);
    if (answer != NULL && is_a(answer, Py_TPFLAGS_DICT_SUBCLASS)) {
        Py_DecRef((PyObject *)*state);     /* a state given back is overwritten: FMI 2.0 */
        *state = (fmi2FMUstate)answer;
        status = fmi2OK;
    } else {
        status = status_of(c, answer, "fmi2GetFMUstate");
        if (status < fmi2Discard)
            status = fmi2Error;
    }
    END(c, status)
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate state)
{
    BEGIN(c, fmi2Error)
    fmi2Status status = status_of(c, PyObject_CallMethod(c->component, "set_fmu_state", "(O)",
                                                         state != NULL ? (PyObject *)state : Py_None), "fmi2SetFMUstate");
    END(c, status)
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate *state)
{
    BEGIN(c, fmi2Error)
    if (state != NULL) {
        Py_DecRef((PyObject *)*state);
        *state = NULL;
    }
    END(c, fmi2OK)
}

/* The serialised state (bytes) or NULL with *status set. */
static PyObject *serialised(Instance *c, fmi2FMUstate state, fmi2Status *status)
{
    PyObject *answer = PyObject_CallMethod(c->component, "serialize_fmu_state", "(O)",
                                           state != NULL ? (PyObject *)state : Py_None);
    if (answer != NULL && is_a(answer, Py_TPFLAGS_BYTES_SUBCLASS)) {
        *status = fmi2OK;
        return answer;
    }
    *status = status_of(c, answer, "fmi2SerializeFMUstate");
    if (*status < fmi2Discard)
        *status = fmi2Error;
    return NULL;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate state, size_t *size)
{
    BEGIN(c, fmi2Error)
    fmi2Status status;
    PyObject *bytes = serialised(c, state, &status);
    if (bytes != NULL)
        *size = (size_t)PyBytes_Size(bytes);
    Py_DecRef(bytes);
    END(c, status)
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate state, fmi2Byte serializedState[], size_t size)
{
    BEGIN(c, fmi2Error)
    fmi2Status status;
    PyObject *bytes = serialised(c, state, &status);
    if (bytes != NULL) {
        if ((size_t)PyBytes_Size(bytes) > size) {
            say(c, fmi2Error, "fmi2SerializeFMUstate: the buffer is smaller than fmi2SerializedFMUstateSize");
            status = fmi2Error;
        } else {
            memcpy(serializedState, PyBytes_AsString(bytes), (size_t)PyBytes_Size(bytes));
        }
    }
    Py_DecRef(bytes);
    END(c, status)
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *state)
{
    BEGIN(c, fmi2Error)
    fmi2Status status;
    PyObject *bytes = PyBytes_FromStringAndSize((const char *)serializedState, (Py_ssize_t)size);
    PyObject *answer = bytes != NULL ? PyObject_CallMethod(c->component, "deserialize_fmu_state", "(O)", bytes) : NULL;
    Py_DecRef(bytes);
    if (answer != NULL && is_a(answer, Py_TPFLAGS_DICT_SUBCLASS)) {
        *state = (fmi2FMUstate)answer;
        status = fmi2OK;
    } else {
        status = status_of(c, answer, "fmi2DeSerializeFMUstate");
        if (status < fmi2Discard)
            status = fmi2Error;
    }
    END(c, status)
}

/* ------------------------------------------------------------------ what these FMUs do not provide */
#define NOT_PROVIDED(what)                                                         \
    {                                                                              \
        BEGIN(c, fmi2Error)                                                        \
        say(c, fmi2Error, what " is not provided by this FMU (see its capability flags)"); \
        END(c, fmi2Error)                                                          \
    }

fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
NOT_PROVIDED("fmi2GetDirectionalDerivative")

fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
NOT_PROVIDED("fmi2SetRealInputDerivatives")

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
NOT_PROVIDED("fmi2GetRealOutputDerivatives")

/* ------------------------------------------------------------------ status inquiry */
/* The Component's (status, value) for status kind s. */
static PyObject *status_value(Instance *c, fmi2StatusKind s, const char *type, fmi2Status *status)
{
    PyObject *answer = PyObject_CallMethod(c->component, "status_value", "is", (int)s, type);
    if (answer != NULL && is_a(answer, Py_TPFLAGS_TUPLE_SUBCLASS) && PyTuple_Size(answer) == 2) {
        *status = (fmi2Status)PyLong_AsLong(PyTuple_GetItem(answer, 0));
        if (*status <= fmi2Warning)
            return answer;
        Py_DecRef(answer);
        return NULL;
    }
    *status = status_of(c, answer, "status inquiry");
    if (*status < fmi2Discard)
        *status = fmi2Error;
    return NULL;
}

fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s, fmi2Status *value)
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetStatus", &s, value, 1)
    fmi2Status status;
    PyObject *answer = status_value(c, s, "status", &status);
    if (answer != NULL)
        *value = (fmi2Status)PyLong_AsLong(PyTuple_GetItem(answer, 1));
    Py_DecRef(answer);
    END(c, status)
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetRealStatus", &s, value, 1)
    fmi2Status status;
    PyObject *answer = status_value(c, s, "real", &status);
    if (answer != NULL)
        *value = PyFloat_AsDouble(PyTuple_GetItem(answer, 1));
    Py_DecRef(answer);
    END(c, status)
}

fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s, fmi2Integer *value)
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetIntegerStatus", &s, value, 1)
    fmi2Status status;
    PyObject *answer = status_value(c, s, "integer", &status);
    if (answer != NULL)
        *value = (fmi2Integer)PyLong_AsLong(PyTuple_GetItem(answer, 1));
    Py_DecRef(answer);
    END(c, status)
}

fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetBooleanStatus", &s, value, 1)
    fmi2Status status;
    PyObject *answer = status_value(c, s, "boolean", &status);
    if (answer != NULL)
        *value = PyObject_IsTrue(PyTuple_GetItem(answer, 1)) == 1 ? fmi2True : fmi2False;
    Py_DecRef(answer);
    END(c, status)
}

fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s, fmi2String *value)
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetStringStatus", &s, value, 1)
    fmi2Status status;
    PyObject *answer = status_value(c, s, "string", &status);
    if (answer != NULL) {
        *value = utf8(PyTuple_GetItem(answer, 1));
        if (*value == NULL) {
            PyErr_Clear();
            status = fmi2Error;
        }
        Py_DecRef(c->strings);         /* keep the text alive like fmi2GetString's */
        c->strings = answer;
        answer = NULL;
    }
    Py_DecRef(answer);
    END(c, status)
}
