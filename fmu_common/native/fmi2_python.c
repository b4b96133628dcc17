/*
 * The project's FMI 2.0 co-simulation binary for its Python slaves (binaries/linux64/<id>.so).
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
 * process ends, so nothing runs after the extension libraries (casadi) were torn down. The binary
 * is linked to libpython (the one of the Python that built it; no LD_PRELOAD), makes libpython's
 * symbols global for the extension modules Python loads, and is never unloaded (-z nodelete), so
 * libpython and every PyObject it holds outlive any fmi2FreeInstance / dlclose order.
 *
 * Built by cosim/fmus/binary.py (python -m cosim.build), with the FMI 2.0 headers that FMPy ships.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
    PyObject *component;           /* fmu_common.fmi2.Component */
    PyObject *messages;            /* its list of (status, category, text), emptied after each call */
    PyObject *strings;             /* the last fmi2GetString answer, kept alive for the host */
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char *name;
} Instance;

static pthread_mutex_t start_lock = PTHREAD_MUTEX_INITIALIZER;

/* ------------------------------------------------------------------ logging */
static void say(const Instance *c, fmi2Status status, const char *text)
{
    if (c->logger != NULL)
        c->logger(c->env, c->name, status, status >= fmi2Error ? "logStatusError" : "logAll", "%s", text);
}

static void drain(Instance *c)
{
    Py_ssize_t i, n = PyList_GET_SIZE(c->messages);
    for (i = 0; i < n; i++) {
        PyObject *m = PyList_GET_ITEM(c->messages, i);
        if (!PyTuple_Check(m) || PyTuple_GET_SIZE(m) != 3)
            continue;
        long status = PyLong_AsLong(PyTuple_GET_ITEM(m, 0));
        const char *category = PyUnicode_AsUTF8(PyTuple_GET_ITEM(m, 1));
        const char *text = PyUnicode_AsUTF8(PyTuple_GET_ITEM(m, 2));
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
    PyObject *type, *value, *trace, *text = NULL;
    char buffer[1024];
    PyErr_Fetch(&type, &value, &trace);
    if (value != NULL)
        text = PyObject_Str(value);
    const char *s = text != NULL ? PyUnicode_AsUTF8(text) : NULL;
    snprintf(buffer, sizeof buffer, "%s failed: %s: %s", what,
             type != NULL ? ((PyTypeObject *)type)->tp_name : "error", s != NULL ? s : "(no text)");
    PyErr_Clear();
    Py_XDECREF(text);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(trace);
    say(c, fmi2Error, buffer);
}

/* ------------------------------------------------------------------ the interpreter */
static int python_alive(void)
{
#if PY_VERSION_HEX >= 0x030D0000
    return Py_IsInitialized() && !Py_IsFinalizing();
#else
    return Py_IsInitialized() && !_Py_IsFinalizing();
#endif
}

/* Start Python if the host has none; "" on success, else why not (static text). */
static const char *start_python(void)
{
    const char *problem = "";
    pthread_mutex_lock(&start_lock);
    if (!Py_IsInitialized()) {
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
        if (PyStatus_Exception(status))
            problem = "could not start the Python interpreter (set PYTHONHOME to the Python that built this FMU)";
        else
            PyEval_SaveThread();              /* every call takes the GIL itself */
    }
    pthread_mutex_unlock(&start_lock);
    return problem;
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
    if (p[0] != '/')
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
        Py_XDECREF(closed);
        Py_DECREF(source);
        source = bytes;
    }
    if (source != NULL && PyBytes_Check(source))
        code = Py_CompileString(PyBytes_AS_STRING(source), file, Py_file_input);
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
                Py_INCREF(bundle_load);
        }
        Py_XDECREF(done);
    }
    Py_XDECREF(name);
    Py_XDECREF(globals);
    Py_XDECREF(code);
    Py_XDECREF(source);
    Py_XDECREF(io);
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
    else if (PyLong_Check(answer))
        status = (fmi2Status)PyLong_AsLong(answer);
    else
        say(c, fmi2Error, "the FMU's Python half answered no status");
    Py_XDECREF(answer);
    return status;
}

static PyObject *refs_tuple(const fmi2ValueReference vr[], size_t n)
{
    PyObject *t = PyTuple_New((Py_ssize_t)n);
    for (size_t i = 0; t != NULL && i < n; i++)
        PyTuple_SET_ITEM(t, i, PyLong_FromUnsignedLong(vr[i]));
    return t;
}

/* Call method `name`(vr tuple, values tuple) for a setter. */
static fmi2Status set_values(Instance *c, const char *name, const fmi2ValueReference vr[], size_t n, PyObject *values)
{
    PyObject *refs = refs_tuple(vr, n);
    PyObject *answer = (refs != NULL && values != NULL) ? PyObject_CallMethod(c->component, name, "OO", refs, values) : NULL;
    Py_XDECREF(refs);
    Py_XDECREF(values);
    return status_of(c, answer, name);
}

/* Call getter `name`(vr tuple): a list of n values, or NULL with *status set (and the reason logged). */
static PyObject *get_values(Instance *c, const char *name, const fmi2ValueReference vr[], size_t n, fmi2Status *status)
{
    PyObject *refs = refs_tuple(vr, n);
    PyObject *answer = refs != NULL ? PyObject_CallMethod(c->component, name, "(O)", refs) : NULL;
    Py_XDECREF(refs);
    if (answer != NULL && PyList_Check(answer) && PyList_GET_SIZE(answer) == (Py_ssize_t)n) {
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
    const char *problem = start_python();
    if (problem[0] != '\0') {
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
    module = PyObject_CallOneArg(load, where);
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
    Py_XDECREF(component);
    Py_XDECREF(module);
    Py_XDECREF(where);
    Py_XDECREF(messages);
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
        Py_XDECREF(answer);
        drain(c);
        Py_XDECREF(c->component);
        Py_XDECREF(c->messages);
        Py_XDECREF(c->strings);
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
        PyTuple_SET_ITEM(names, i, categories[i] != NULL ? PyUnicode_FromString(categories[i]) : Py_NewRef(Py_None));
    PyObject *answer = names != NULL ? PyObject_CallMethod(c->component, "set_debug_logging", "iO", (int)loggingOn, names) : NULL;
    Py_XDECREF(names);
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
        PyTuple_SET_ITEM(values, i, PyFloat_FromDouble(value[i]));
    fmi2Status status = set_values(c, "set_real", vr, nvr, values);
    END(c, status)
}

fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2SetInteger", vr, value, nvr)
    PyObject *values = PyTuple_New((Py_ssize_t)nvr);
    for (size_t i = 0; values != NULL && i < nvr; i++)
        PyTuple_SET_ITEM(values, i, PyLong_FromLong(value[i]));
    fmi2Status status = set_values(c, "set_integer", vr, nvr, values);
    END(c, status)
}

fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2SetBoolean", vr, value, nvr)
    PyObject *values = PyTuple_New((Py_ssize_t)nvr);
    for (size_t i = 0; values != NULL && i < nvr; i++)
        PyTuple_SET_ITEM(values, i, PyBool_FromLong(value[i] != fmi2False));
    fmi2Status status = set_values(c, "set_boolean", vr, nvr, values);
    END(c, status)
}

fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2SetString", vr, value, nvr)
    PyObject *values = PyTuple_New((Py_ssize_t)nvr);
    for (size_t i = 0; values != NULL && i < nvr; i++)   /* NULL stays None: the Python half refuses it */
        PyTuple_SET_ITEM(values, i, value[i] != NULL ? PyUnicode_DecodeUTF8(value[i], (Py_ssize_t)strlen(value[i]), "replace")
                                                     : Py_NewRef(Py_None));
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
        value[i] = PyFloat_AsDouble(PyList_GET_ITEM(list, i));
    if (list != NULL && PyErr_Occurred()) {
        say_exception(c, "fmi2GetReal");
        status = fmi2Error;
    }
    Py_XDECREF(list);
    END(c, status)
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetInteger", vr, value, nvr)
    fmi2Status status;
    PyObject *list = get_values(c, "get_integer", vr, nvr, &status);
    for (size_t i = 0; list != NULL && i < nvr; i++)
        value[i] = (fmi2Integer)PyLong_AsLong(PyList_GET_ITEM(list, i));
    if (list != NULL && PyErr_Occurred()) {
        say_exception(c, "fmi2GetInteger");
        status = fmi2Error;
    }
    Py_XDECREF(list);
    END(c, status)
}

fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetBoolean", vr, value, nvr)
    fmi2Status status;
    PyObject *list = get_values(c, "get_boolean", vr, nvr, &status);
    for (size_t i = 0; list != NULL && i < nvr; i++)
        value[i] = PyObject_IsTrue(PyList_GET_ITEM(list, i)) == 1 ? fmi2True : fmi2False;
    Py_XDECREF(list);
    END(c, status)
}

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetString", vr, value, nvr)
    fmi2Status status;
    PyObject *list = get_values(c, "get_string", vr, nvr, &status);
    for (size_t i = 0; list != NULL && i < nvr; i++) {
        value[i] = PyUnicode_AsUTF8(PyList_GET_ITEM(list, i));   /* valid while `list` lives */
        if (value[i] == NULL) {
            say_exception(c, "fmi2GetString");
            status = fmi2Error;
            break;
        }
    }
    if (list != NULL) {                 /* the strings stay valid until the next fmi2GetString */
        Py_XDECREF(c->strings);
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
    if (answer != NULL && PyDict_Check(answer)) {
        Py_XDECREF((PyObject *)*state);     /* a state given back is overwritten: FMI 2.0 */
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
        Py_XDECREF((PyObject *)*state);
        *state = NULL;
    }
    END(c, fmi2OK)
}

/* The serialised state (bytes) or NULL with *status set. */
static PyObject *serialised(Instance *c, fmi2FMUstate state, fmi2Status *status)
{
    PyObject *answer = PyObject_CallMethod(c->component, "serialize_fmu_state", "(O)",
                                           state != NULL ? (PyObject *)state : Py_None);
    if (answer != NULL && PyBytes_Check(answer)) {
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
        *size = (size_t)PyBytes_GET_SIZE(bytes);
    Py_XDECREF(bytes);
    END(c, status)
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate state, fmi2Byte serializedState[], size_t size)
{
    BEGIN(c, fmi2Error)
    fmi2Status status;
    PyObject *bytes = serialised(c, state, &status);
    if (bytes != NULL) {
        if ((size_t)PyBytes_GET_SIZE(bytes) > size) {
            say(c, fmi2Error, "fmi2SerializeFMUstate: the buffer is smaller than fmi2SerializedFMUstateSize");
            status = fmi2Error;
        } else {
            memcpy(serializedState, PyBytes_AS_STRING(bytes), (size_t)PyBytes_GET_SIZE(bytes));
        }
    }
    Py_XDECREF(bytes);
    END(c, status)
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *state)
{
    BEGIN(c, fmi2Error)
    fmi2Status status;
    PyObject *answer = PyObject_CallMethod(c->component, "deserialize_fmu_state", "y#", serializedState, (Py_ssize_t)size);
    if (answer != NULL && PyDict_Check(answer)) {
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
    if (answer != NULL && PyTuple_Check(answer) && PyTuple_GET_SIZE(answer) == 2) {
        *status = (fmi2Status)PyLong_AsLong(PyTuple_GET_ITEM(answer, 0));
        if (*status <= fmi2Warning)
            return answer;
        Py_DECREF(answer);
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
        *value = (fmi2Status)PyLong_AsLong(PyTuple_GET_ITEM(answer, 1));
    Py_XDECREF(answer);
    END(c, status)
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetRealStatus", &s, value, 1)
    fmi2Status status;
    PyObject *answer = status_value(c, s, "real", &status);
    if (answer != NULL)
        *value = PyFloat_AsDouble(PyTuple_GET_ITEM(answer, 1));
    Py_XDECREF(answer);
    END(c, status)
}

fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s, fmi2Integer *value)
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetIntegerStatus", &s, value, 1)
    fmi2Status status;
    PyObject *answer = status_value(c, s, "integer", &status);
    if (answer != NULL)
        *value = (fmi2Integer)PyLong_AsLong(PyTuple_GET_ITEM(answer, 1));
    Py_XDECREF(answer);
    END(c, status)
}

fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetBooleanStatus", &s, value, 1)
    fmi2Status status;
    PyObject *answer = status_value(c, s, "boolean", &status);
    if (answer != NULL)
        *value = PyObject_IsTrue(PyTuple_GET_ITEM(answer, 1)) == 1 ? fmi2True : fmi2False;
    Py_XDECREF(answer);
    END(c, status)
}

fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s, fmi2String *value)
{
    BEGIN(c, fmi2Error)
    ARRAYS(c, "fmi2GetStringStatus", &s, value, 1)
    fmi2Status status;
    PyObject *answer = status_value(c, s, "string", &status);
    if (answer != NULL) {
        *value = PyUnicode_AsUTF8(PyTuple_GET_ITEM(answer, 1));
        if (*value == NULL) {
            PyErr_Clear();
            status = fmi2Error;
        }
        Py_XDECREF(c->strings);         /* keep the text alive like fmi2GetString's */
        c->strings = answer;
        answer = NULL;
    }
    Py_XDECREF(answer);
    END(c, status)
}
