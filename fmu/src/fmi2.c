/*
 * FMI 2.0 glue for the quadrotor model: Model Exchange and Co-Simulation in
 * one binary. Every function checks the instance, the interface type, the
 * state machine and its arguments, then calls into model.c. Problems are
 * reported as fmi2Error with a message through the environment's logger;
 * nothing aborts the process.
 *
 * A refused call (wrong mode, bad argument, value out of range) has no effect
 * and leaves the instance in its mode. A numerical failure (a state or
 * derivative that is no longer finite) puts the instance in the Error mode,
 * from which fmi2SetFMUstate, fmi2Reset or fmi2FreeInstance lead out.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"
#include "variables.h" /* generated from fmu/variables.py */

/* ------------------------------------------------------------ instance */

typedef enum {
    MODE_INSTANTIATED = 1u << 0,
    MODE_INITIALIZATION = 1u << 1,
    MODE_EVENT = 1u << 2,           /* Model Exchange only */
    MODE_CONTINUOUS_TIME = 1u << 3, /* Model Exchange only */
    MODE_STEP_COMPLETE = 1u << 4,   /* Co-Simulation only */
    MODE_TERMINATED = 1u << 5,
    MODE_ERROR = 1u << 6
} Mode;

#define MODES_ANY 0x7Fu
#define MODES_BEFORE_INIT_END (MODE_INSTANTIATED | MODE_INITIALIZATION)
#define MODES_RUNNING (MODE_EVENT | MODE_CONTINUOUS_TIME | MODE_STEP_COMPLETE)
#define MODES_SETTABLE (MODES_BEFORE_INIT_END | MODES_RUNNING)
#define MODES_READABLE (MODE_INITIALIZATION | MODES_RUNNING | MODE_TERMINATED | MODE_ERROR)

typedef enum { LOG_STATUS_ERROR, LOG_CALLS, N_LOG_CATEGORIES } LogCategory;

static const char *const LOG_CATEGORY_NAMES[N_LOG_CATEGORIES] = {"logStatusError", "logCalls"};

typedef enum { FOR_ANY_INTERFACE, FOR_MODEL_EXCHANGE, FOR_CO_SIMULATION } Interface;

typedef struct {
    fmi2Type type;
    char *name;
    fmi2CallbackFunctions callbacks; /* memory callbacks never NULL here */
    bool log_enabled[N_LOG_CATEGORIES];
    Mode mode;
    ModelData data;
} Instance;

/* What fmi2GetFMUstate saves and fmi2SerializeFMUstate writes out. */
typedef struct {
    char guid[sizeof MODEL_GUID];
    fmi2Type type;
    Mode mode;
    ModelData data;
} SavedState;

/* Relative tolerance on currentCommunicationPoint against the FMU time. */
#define TIME_MATCH_TOLERANCE 1e-9

static const char *mode_name(Mode mode) {
    switch (mode) {
    case MODE_INSTANTIATED: return "Instantiated";
    case MODE_INITIALIZATION: return "InitializationMode";
    case MODE_EVENT: return "EventMode";
    case MODE_CONTINUOUS_TIME: return "ContinuousTimeMode";
    case MODE_STEP_COMPLETE: return "StepComplete";
    case MODE_TERMINATED: return "Terminated";
    case MODE_ERROR: return "Error";
    }
    return "unknown";
}

/* ------------------------------------------------------------- logging */

#define LOG_BUFFER_SIZE 1024

#if defined(__GNUC__)
#define PRINTF_FORMAT(format_index, first_argument) \
    __attribute__((format(printf, format_index, first_argument)))
#else
#define PRINTF_FORMAT(format_index, first_argument)
#endif

/* The logger treats its message as a printf format: double every '%'. */
static void escape_percent(const char *text, char *out, size_t out_size) {
    size_t j = 0;
    for (size_t i = 0; text[i] != '\0' && j + 2 < out_size; i++) {
        if (text[i] == '%') {
            out[j++] = '%';
        }
        out[j++] = text[i];
    }
    out[j] = '\0';
}

static void emit(const fmi2CallbackFunctions *callbacks, const char *instance_name,
                 fmi2Status status, const char *category, const char *format, va_list args) {
    if (callbacks == NULL || callbacks->logger == NULL) {
        return;
    }
    char text[LOG_BUFFER_SIZE];
    char escaped[2 * LOG_BUFFER_SIZE];
    vsnprintf(text, sizeof text, format, args);
    escape_percent(text, escaped, sizeof escaped);
    callbacks->logger(callbacks->componentEnvironment, instance_name, status, category, escaped);
}

/* Log through callbacks before an instance exists (fmi2Instantiate). */
PRINTF_FORMAT(3, 4)
static void log_instantiation_error(const fmi2CallbackFunctions *callbacks,
                                    const char *instance_name, const char *format, ...) {
    va_list args;
    va_start(args, format);
    emit(callbacks, instance_name, fmi2Error, LOG_CATEGORY_NAMES[LOG_STATUS_ERROR], format, args);
    va_end(args);
}

PRINTF_FORMAT(4, 5)
static void log_message(const Instance *inst, LogCategory category, fmi2Status status,
                        const char *format, ...) {
    if (!inst->log_enabled[category]) {
        return;
    }
    va_list args;
    va_start(args, format);
    emit(&inst->callbacks, inst->name, status, LOG_CATEGORY_NAMES[category], format, args);
    va_end(args);
}

#define log_error(inst, ...) log_message((inst), LOG_STATUS_ERROR, fmi2Error, __VA_ARGS__)
#define log_call(inst, ...) log_message((inst), LOG_CALLS, fmi2OK, __VA_ARGS__)

/* ------------------------------------------------------ common checks */

/* Check the instance, its interface and its mode at the start of a call. */
static bool enter(Instance *inst, const char *function, Interface interface,
                  unsigned allowed_modes) {
    if (inst == NULL) {
        return false; /* nothing to log through */
    }
    if (interface == FOR_MODEL_EXCHANGE && inst->type != fmi2ModelExchange) {
        log_error(inst, "%s is a Model Exchange function, but this instance is Co-Simulation",
                  function);
        return false;
    }
    if (interface == FOR_CO_SIMULATION && inst->type != fmi2CoSimulation) {
        log_error(inst, "%s is a Co-Simulation function, but this instance is Model Exchange",
                  function);
        return false;
    }
    if ((inst->mode & allowed_modes) == 0) {
        log_error(inst, "%s is not allowed in mode %s", function, mode_name(inst->mode));
        return false;
    }
    log_call(inst, "%s (mode %s, t = %.17g s)", function, mode_name(inst->mode),
             inst->data.time);
    return true;
}

/* Log "function: problem" and return false unless condition holds. */
static bool require(Instance *inst, bool condition, const char *function, const char *problem) {
    if (!condition) {
        log_error(inst, "%s: %s", function, problem);
    }
    return condition;
}

#define ARRAYS_PRESENT(n, a, b) ((n) == 0 || ((a) != NULL && (b) != NULL))

/* A numerical failure: log it and put the instance in the Error mode. */
static fmi2Status fail(Instance *inst, const char *function, const char *problem) {
    inst->mode = MODE_ERROR;
    log_error(inst, "%s: %s; the instance is now in mode Error (restore a saved FMU state, "
                    "reset or free it)", function, problem);
    return fmi2Error;
}

/* ---------------------------------------------------- memory and reset */

static void *allocate(const Instance *inst, size_t size) {
    void *memory = inst->callbacks.allocateMemory(1, size);
    if (memory != NULL) {
        memset(memory, 0, size);
    }
    return memory;
}

static void release(const Instance *inst, void *memory) {
    if (memory != NULL) {
        inst->callbacks.freeMemory(memory);
    }
}

/* Start values from the variable table, state from the initial-state parameters. */
static void load_start_values(ModelData *md) {
    memset(md, 0, sizeof *md);
    set_start_values(md);
    md->time = 0.0;
    model_reset_state(md);
    (void)model_update_actuators(md); /* finite for the table's start values */
}

/* ------------------------------------------ inquiry, logging, lifetime */

const char *fmi2GetTypesPlatform(void) {
    return fmi2TypesPlatform;
}

const char *fmi2GetVersion(void) {
    return fmi2Version;
}

static int log_category_index(const char *name) {
    for (int i = 0; i < N_LOG_CATEGORIES; i++) {
        if (name != NULL && strcmp(name, LOG_CATEGORY_NAMES[i]) == 0) {
            return i;
        }
    }
    return -1;
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_ANY)) {
        return fmi2Error;
    }
    if (!require(inst, nCategories == 0 || categories != NULL, __func__, "categories is NULL")) {
        return fmi2Error;
    }
    for (size_t i = 0; i < nCategories; i++) {
        if (log_category_index(categories[i]) < 0) {
            log_error(inst, "%s: unknown log category \"%s\" (known: logStatusError, logCalls)",
                      __func__, categories[i] != NULL ? categories[i] : "(null)");
            return fmi2Error;
        }
    }
    const bool enabled = loggingOn != fmi2False;
    if (nCategories == 0) { /* all categories */
        for (int i = 0; i < N_LOG_CATEGORIES; i++) {
            inst->log_enabled[i] = enabled;
        }
    }
    for (size_t i = 0; i < nCategories; i++) {
        inst->log_enabled[log_category_index(categories[i])] = enabled;
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; /* the model needs no resources */
    (void)visible;             /* and has no user interface */
    if (functions == NULL) {
        return NULL;
    }
    const char *name_for_log = instanceName != NULL ? instanceName : "(null)";
    if (instanceName == NULL || instanceName[0] == '\0') {
        log_instantiation_error(functions, name_for_log,
                                "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        log_instantiation_error(functions, name_for_log,
                                "fmi2Instantiate: fmuType %d is neither fmi2ModelExchange nor "
                                "fmi2CoSimulation", (int)fmuType);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_instantiation_error(functions, name_for_log,
                                "fmi2Instantiate: GUID %s does not match this binary's %s "
                                "(modelDescription.xml and binary from different builds?)",
                                fmuGUID != NULL ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }

    fmi2CallbackFunctions callbacks = *functions;
    if (callbacks.allocateMemory == NULL || callbacks.freeMemory == NULL) {
        callbacks.allocateMemory = calloc;
        callbacks.freeMemory = free;
    }
    Instance *inst = callbacks.allocateMemory(1, sizeof *inst);
    char *name = callbacks.allocateMemory(strlen(instanceName) + 1, 1);
    if (inst == NULL || name == NULL) {
        if (inst != NULL) callbacks.freeMemory(inst);
        if (name != NULL) callbacks.freeMemory(name);
        log_instantiation_error(functions, name_for_log, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(inst, 0, sizeof *inst);
    strcpy(name, instanceName);

    inst->type = fmuType;
    inst->name = name;
    inst->callbacks = callbacks;
    inst->log_enabled[LOG_STATUS_ERROR] = true; /* errors are reported unless switched off */
    inst->log_enabled[LOG_CALLS] = loggingOn != fmi2False;
    inst->mode = MODE_INSTANTIATED;
    load_start_values(&inst->data);
    log_call(inst, "fmi2Instantiate (%s)",
             fmuType == fmi2ModelExchange ? "Model Exchange" : "Co-Simulation");
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) {
        return;
    }
    log_call(inst, "fmi2FreeInstance");
    fmi2CallbackFreeMemory free_memory = inst->callbacks.freeMemory;
    free_memory(inst->name);
    free_memory(inst);
}

/* ----------------------------------------------------- initialisation */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *inst = (Instance *)c;
    (void)toleranceDefined; /* fixed-step RK4: max_step sets the accuracy */
    (void)tolerance;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODE_INSTANTIATED)) {
        return fmi2Error;
    }
    if (!require(inst, isfinite(startTime), __func__, "startTime must be finite")) {
        return fmi2Error;
    }
    if (!require(inst, !stopTimeDefined || (isfinite(stopTime) && stopTime >= startTime),
                 __func__, "stopTime must be finite and >= startTime")) {
        return fmi2Error;
    }
    inst->data.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODE_INSTANTIATED)) {
        return fmi2Error;
    }
    model_reset_state(&inst->data);
    inst->mode = MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODE_INITIALIZATION)) {
        return fmi2Error;
    }
    const char *problem = model_validate_parameters(&inst->data.param);
    if (problem != NULL) { /* cannot happen through fmi2SetReal, checked again anyway */
        log_error(inst, "%s: %s", __func__, problem);
        return fmi2Error;
    }
    model_reset_state(&inst->data);
    inst->mode = inst->type == fmi2ModelExchange ? MODE_EVENT : MODE_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_RUNNING)) {
        return fmi2Error;
    }
    inst->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_ANY)) {
        return fmi2Error;
    }
    load_start_values(&inst->data);
    inst->mode = MODE_INSTANTIATED;
    return fmi2OK;
}

/* ------------------------------------------------------- get and set */

static const char *type_name(VariableType type) {
    return type == VARIABLE_REAL ? "Real" : "Boolean";
}

static bool is_variable_of_type(fmi2ValueReference vr, VariableType type) {
    return vr < N_VARIABLES && VARIABLE_INFO[vr].type == type;
}

/* Whether the variable vr may be set now; logs why not. */
static bool check_settable(Instance *inst, fmi2ValueReference vr, VariableType type,
                           const char *function) {
    if (!is_variable_of_type(vr, type)) {
        log_error(inst, "%s: %u is not the value reference of a %s variable", function, vr,
                  type_name(type));
        return false;
    }
    const VariableInfo *info = &VARIABLE_INFO[vr];
    switch (info->causality) {
    case CAUSALITY_INPUT:
        return true;
    case CAUSALITY_PARAMETER:
        if (inst->mode & MODES_BEFORE_INIT_END) {
            return true;
        }
        log_error(inst, "%s: %s is a fixed parameter; it can only be set before "
                        "fmi2ExitInitializationMode (mode is %s)",
                  function, info->name, mode_name(inst->mode));
        return false;
    case CAUSALITY_OUTPUT:
    case CAUSALITY_LOCAL:
        break;
    }
    if (info->initial_value_parameter != NULL) {
        log_error(inst, "%s: %s is a state calculated by the model and cannot be set; set its "
                        "initial value through the parameter %s before initialisation",
                  function, info->name, info->initial_value_parameter);
    } else {
        log_error(inst, "%s: %s is calculated by the model and cannot be set", function,
                  info->name);
    }
    return false;
}

/*
 * Make trial (a modified copy of the instance data) current if its parameters
 * are valid and its actuator outputs finite; otherwise keep the old values.
 */
static fmi2Status commit_settings(Instance *inst, ModelData *trial, const char *function) {
    const char *problem = model_validate_parameters(&trial->param);
    if (problem != NULL) {
        log_error(inst, "%s: %s; nothing was set", function, problem);
        return fmi2Error;
    }
    if (model_update_actuators(trial) != MODEL_OK) {
        log_error(inst, "%s: these inputs and parameters need rotor speeds beyond the "
                        "floating-point range; nothing was set", function);
        return fmi2Error;
    }
    if (inst->mode & MODES_BEFORE_INIT_END) {
        model_reset_state(trial); /* the states are calculated from <state>_0 */
    }
    inst->data = *trial;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_READABLE)) {
        return fmi2Error;
    }
    if (!require(inst, ARRAYS_PRESENT(nvr, vr, value), __func__, "vr or value is NULL")) {
        return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        if (!is_variable_of_type(vr[i], VARIABLE_REAL)) {
            log_error(inst, "%s: %u is not the value reference of a Real variable", __func__,
                      vr[i]);
            return fmi2Error;
        }
        if (VARIABLE_INFO[vr[i]].is_state_derivative) {
            (void)model_update_derivatives(&inst->data); /* finiteness checked below */
        }
        const double field = *real_variable(&inst->data, vr[i]);
        if (!isfinite(field)) {
            log_error(inst, "%s: %s is not finite", __func__, VARIABLE_INFO[vr[i]].name);
            return fmi2Error;
        }
        value[i] = field;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_SETTABLE)) {
        return fmi2Error;
    }
    if (!require(inst, ARRAYS_PRESENT(nvr, vr, value), __func__, "vr or value is NULL")) {
        return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        if (!check_settable(inst, vr[i], VARIABLE_REAL, __func__)) {
            return fmi2Error;
        }
        if (!isfinite(value[i])) {
            log_error(inst, "%s: value %g for %s is not finite; nothing was set", __func__,
                      value[i], VARIABLE_INFO[vr[i]].name);
            return fmi2Error;
        }
    }
    ModelData trial = inst->data;
    for (size_t i = 0; i < nvr; i++) {
        *real_variable(&trial, vr[i]) = value[i];
    }
    return commit_settings(inst, &trial, __func__);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_READABLE)) {
        return fmi2Error;
    }
    if (!require(inst, ARRAYS_PRESENT(nvr, vr, value), __func__, "vr or value is NULL")) {
        return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        if (!is_variable_of_type(vr[i], VARIABLE_BOOLEAN)) {
            log_error(inst, "%s: %u is not the value reference of a Boolean variable",
                      __func__, vr[i]);
            return fmi2Error;
        }
        value[i] = *boolean_variable(&inst->data, vr[i]) ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_SETTABLE)) {
        return fmi2Error;
    }
    if (!require(inst, ARRAYS_PRESENT(nvr, vr, value), __func__, "vr or value is NULL")) {
        return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        if (!check_settable(inst, vr[i], VARIABLE_BOOLEAN, __func__)) {
            return fmi2Error;
        }
        if (value[i] != fmi2True && value[i] != fmi2False) {
            log_error(inst, "%s: %d for %s is neither fmi2True nor fmi2False; nothing was set",
                      __func__, (int)value[i], VARIABLE_INFO[vr[i]].name);
            return fmi2Error;
        }
    }
    ModelData trial = inst->data;
    for (size_t i = 0; i < nvr; i++) {
        *boolean_variable(&trial, vr[i]) = value[i] == fmi2True;
    }
    return commit_settings(inst, &trial, __func__);
}

/* The model has no Integer and no String variables. */
static fmi2Status no_variables_of_type(Instance *inst, const char *function, unsigned modes,
                                       const fmi2ValueReference vr[], size_t nvr,
                                       const void *value, const char *type) {
    if (!enter(inst, function, FOR_ANY_INTERFACE, modes)) {
        return fmi2Error;
    }
    if (!require(inst, ARRAYS_PRESENT(nvr, vr, value), function, "vr or value is NULL")) {
        return fmi2Error;
    }
    if (nvr > 0) {
        log_error(inst, "%s: %u is not the value reference of a %s variable (the model has none)",
                  function, vr[0], type);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    return no_variables_of_type((Instance *)c, __func__, MODES_READABLE, vr, nvr, value,
                                "Integer");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    return no_variables_of_type((Instance *)c, __func__, MODES_SETTABLE, vr, nvr, value,
                                "Integer");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    return no_variables_of_type((Instance *)c, __func__, MODES_READABLE, vr, nvr, value,
                                "String");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    return no_variables_of_type((Instance *)c, __func__, MODES_SETTABLE, vr, nvr, value,
                                "String");
}

/* ---------------------------------------------------------- FMU state */

/* Whether saved is a state of this model and interface type, with sane content. */
static bool check_saved_state(Instance *inst, const SavedState *saved, const char *function) {
    if (memcmp(saved->guid, MODEL_GUID, sizeof saved->guid) != 0) {
        log_error(inst, "%s: the FMU state does not belong to this model (GUID differs)",
                  function);
        return false;
    }
    if (saved->type != inst->type) {
        log_error(inst, "%s: the FMU state was saved by a %s instance", function,
                  saved->type == fmi2ModelExchange ? "Model Exchange" : "Co-Simulation");
        return false;
    }
    const unsigned allowed = MODES_BEFORE_INIT_END | MODE_TERMINATED | MODE_ERROR
                             | (inst->type == fmi2ModelExchange
                                    ? (MODE_EVENT | MODE_CONTINUOUS_TIME)
                                    : MODE_STEP_COMPLETE);
    const char *problem = model_validate_parameters(&saved->data.param);
    const bool finite = model_all_finite(saved->data.state, N_STATES)
                        && isfinite(saved->data.time);
    if ((saved->mode & allowed) == 0 || problem != NULL || !finite) {
        log_error(inst, "%s: the FMU state is corrupt", function);
        return false;
    }
    return true;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_ANY)) {
        return fmi2Error;
    }
    if (!require(inst, FMUstate != NULL, __func__, "FMUstate is NULL")) {
        return fmi2Error;
    }
    SavedState *saved = (SavedState *)*FMUstate; /* non-NULL: overwrite an earlier state */
    if (saved == NULL) {
        saved = allocate(inst, sizeof *saved);
        if (!require(inst, saved != NULL, __func__, "out of memory")) {
            return fmi2Error;
        }
    }
    memcpy(saved->guid, MODEL_GUID, sizeof saved->guid);
    saved->type = inst->type;
    saved->mode = inst->mode;
    saved->data = inst->data;
    *FMUstate = saved;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_ANY)) {
        return fmi2Error;
    }
    const SavedState *saved = (const SavedState *)FMUstate;
    if (!require(inst, saved != NULL, __func__, "FMUstate is NULL")
        || !check_saved_state(inst, saved, __func__)) {
        return fmi2Error;
    }
    inst->mode = saved->mode;
    inst->data = saved->data;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_ANY)) {
        return fmi2Error;
    }
    if (!require(inst, FMUstate != NULL, __func__, "FMUstate is NULL")) {
        return fmi2Error;
    }
    release(inst, *FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_ANY)) {
        return fmi2Error;
    }
    if (!require(inst, FMUstate != NULL && size != NULL, __func__, "FMUstate or size is NULL")) {
        return fmi2Error;
    }
    *size = sizeof(SavedState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_ANY)) {
        return fmi2Error;
    }
    if (!require(inst, FMUstate != NULL && serializedState != NULL, __func__,
                 "FMUstate or serializedState is NULL")
        || !require(inst, size >= sizeof(SavedState), __func__,
                    "size is smaller than fmi2SerializedFMUstateSize")) {
        return fmi2Error;
    }
    memcpy(serializedState, FMUstate, sizeof(SavedState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_ANY)) {
        return fmi2Error;
    }
    if (!require(inst, serializedState != NULL && FMUstate != NULL, __func__,
                 "serializedState or FMUstate is NULL")
        || !require(inst, size == sizeof(SavedState), __func__,
                    "size does not match a serialized state of this model")) {
        return fmi2Error;
    }
    SavedState candidate;
    memcpy(&candidate, serializedState, sizeof candidate);
    if (!check_saved_state(inst, &candidate, __func__)) {
        return fmi2Error;
    }
    SavedState *saved = (SavedState *)*FMUstate;
    if (saved == NULL) {
        saved = allocate(inst, sizeof *saved);
        if (!require(inst, saved != NULL, __func__, "out of memory")) {
            return fmi2Error;
        }
    }
    *saved = candidate;
    *FMUstate = saved;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    Instance *inst = (Instance *)c;
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    if (!enter(inst, __func__, FOR_ANY_INTERFACE, MODES_ANY)) {
        return fmi2Error;
    }
    log_error(inst, "%s: not provided (providesDirectionalDerivative=\"false\")", __func__);
    return fmi2Error;
}

/* ------------------------------------------------------ Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_MODEL_EXCHANGE, MODE_EVENT | MODE_CONTINUOUS_TIME)) {
        return fmi2Error;
    }
    inst->mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_MODEL_EXCHANGE, MODE_EVENT)) {
        return fmi2Error;
    }
    if (!require(inst, eventInfo != NULL, __func__, "eventInfo is NULL")) {
        return fmi2Error;
    }
    /* No discrete states, no events: nothing ever changes here. */
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_MODEL_EXCHANGE, MODE_EVENT)) {
        return fmi2Error;
    }
    inst->mode = MODE_CONTINUOUS_TIME;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    Instance *inst = (Instance *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enter(inst, __func__, FOR_MODEL_EXCHANGE, MODE_CONTINUOUS_TIME)) {
        return fmi2Error;
    }
    if (!require(inst, enterEventMode != NULL && terminateSimulation != NULL, __func__,
                 "enterEventMode or terminateSimulation is NULL")) {
        return fmi2Error;
    }
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_MODEL_EXCHANGE, MODE_EVENT | MODE_CONTINUOUS_TIME)) {
        return fmi2Error;
    }
    if (!require(inst, isfinite(time), __func__, "time must be finite")) {
        return fmi2Error;
    }
    inst->data.time = time;
    return fmi2OK;
}

static bool check_state_vector(Instance *inst, const void *x, size_t nx, const char *function) {
    if (!require(inst, x != NULL, function, "the state vector is NULL")) {
        return false;
    }
    if (nx != N_STATES) {
        log_error(inst, "%s: nx = %u, but the model has %d continuous states", function,
                  (unsigned)nx, N_STATES);
        return false;
    }
    return true;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_MODEL_EXCHANGE, MODE_CONTINUOUS_TIME)
        || !check_state_vector(inst, x, nx, __func__)) {
        return fmi2Error;
    }
    if (!require(inst, model_all_finite(x, N_STATES), __func__,
                 "the state vector is not finite; nothing was set")) {
        return fmi2Error;
    }
    memcpy(inst->data.state, x, sizeof inst->data.state);
    model_state_changed(&inst->data);
    return fmi2OK;
}

#define MODES_ME_EVALUATION \
    (MODE_INITIALIZATION | MODE_EVENT | MODE_CONTINUOUS_TIME | MODE_TERMINATED | MODE_ERROR)

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_MODEL_EXCHANGE, MODES_ME_EVALUATION)
        || !check_state_vector(inst, derivatives, nx, __func__)) {
        return fmi2Error;
    }
    if (model_update_derivatives(&inst->data) != MODEL_OK) {
        return fail(inst, __func__, "the state derivative is not finite");
    }
    memcpy(derivatives, inst->data.derivative, sizeof inst->data.derivative);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    Instance *inst = (Instance *)c;
    (void)eventIndicators;
    if (!enter(inst, __func__, FOR_MODEL_EXCHANGE, MODES_ME_EVALUATION)) {
        return fmi2Error;
    }
    if (ni != 0) {
        log_error(inst, "%s: ni = %u, but the model has no event indicators", __func__,
                  (unsigned)ni);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_MODEL_EXCHANGE, MODES_ME_EVALUATION)
        || !check_state_vector(inst, x, nx, __func__)) {
        return fmi2Error;
    }
    memcpy(x, inst->data.state, sizeof inst->data.state);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[],
                                             size_t nx) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_MODEL_EXCHANGE, MODE_INSTANTIATED | MODES_ME_EVALUATION)
        || !check_state_vector(inst, x_nominal, nx, __func__)) {
        return fmi2Error;
    }
    for (int i = 0; i < N_STATES; i++) {
        x_nominal[i] = 1.0;
    }
    return fmi2OK;
}

/* -------------------------------------------------------- Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    if (!enter(inst, __func__, FOR_CO_SIMULATION, MODES_ANY)) {
        return fmi2Error;
    }
    log_error(inst, "%s: not supported (canInterpolateInputs=\"false\")", __func__);
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    if (!enter(inst, __func__, FOR_CO_SIMULATION, MODES_ANY)) {
        return fmi2Error;
    }
    log_error(inst, "%s: not supported (maxOutputDerivativeOrder=\"0\")", __func__);
    return fmi2Error;
}

static bool matches_fmu_time(double communication_point, double fmu_time) {
    const double scale = fabs(fmu_time) > 1.0 ? fabs(fmu_time) : 1.0;
    return fabs(communication_point - fmu_time) <= TIME_MATCH_TOLERANCE * scale;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = (Instance *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enter(inst, __func__, FOR_CO_SIMULATION, MODE_STEP_COMPLETE)) {
        return fmi2Error;
    }
    if (!(isfinite(communicationStepSize) && communicationStepSize > 0.0)) {
        log_error(inst, "%s: communicationStepSize = %g s must be finite and > 0", __func__,
                  communicationStepSize);
        return fmi2Error;
    }
    if (!(isfinite(currentCommunicationPoint)
          && matches_fmu_time(currentCommunicationPoint, inst->data.time))) {
        log_error(inst, "%s: currentCommunicationPoint = %.17g s does not match the FMU time "
                        "%.17g s", __func__, currentCommunicationPoint, inst->data.time);
        return fmi2Error;
    }
    switch (model_step(&inst->data, communicationStepSize)) {
    case MODEL_OK:
        break;
    case MODEL_TOO_MANY_SUBSTEPS:
        log_error(inst, "%s: a step of %g s needs more than %ld RK4 substeps of max_step = %g s",
                  __func__, communicationStepSize, MODEL_MAX_SUBSTEPS,
                  inst->data.param.max_step);
        return fmi2Error;
    case MODEL_NON_FINITE: {
        char problem[160];
        snprintf(problem, sizeof problem,
                 "the state became non-finite in the step from t = %.17g s to t = %.17g s",
                 currentCommunicationPoint, currentCommunicationPoint + communicationStepSize);
        return fail(inst, __func__, problem);
    }
    }
    inst->data.time = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (!enter(inst, __func__, FOR_CO_SIMULATION, MODES_ANY)) {
        return fmi2Error;
    }
    log_error(inst, "%s: no asynchronous step to cancel (fmi2DoStep never returns fmi2Pending)",
              __func__);
    return fmi2Error;
}

#define MODES_CS_STATUS (MODE_STEP_COMPLETE | MODE_TERMINATED | MODE_ERROR)

/* Common checks of the fmi2Get*Status functions: a CS instance after a step, a non-NULL value. */
static bool enter_status_query(Instance *inst, const char *function, bool value_given) {
    return enter(inst, function, FOR_CO_SIMULATION, MODES_CS_STATUS)
           && require(inst, value_given, function, "value is NULL");
}

/* The status kind s is not provided by this FMU. */
static fmi2Status status_not_available(Instance *inst, const char *function, fmi2StatusKind s) {
    log_message(inst, LOG_STATUS_ERROR, fmi2Discard,
                "%s: status kind %d is not available (fmi2DoStep is synchronous)", function,
                (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    Instance *inst = (Instance *)c;
    if (!enter_status_query(inst, __func__, value != NULL)) {
        return fmi2Error;
    }
    return status_not_available(inst, __func__, s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = (Instance *)c;
    if (!enter_status_query(inst, __func__, value != NULL)) {
        return fmi2Error;
    }
    if (s != fmi2LastSuccessfulTime) {
        return status_not_available(inst, __func__, s);
    }
    *value = inst->data.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    Instance *inst = (Instance *)c;
    if (!enter_status_query(inst, __func__, value != NULL)) {
        return fmi2Error;
    }
    return status_not_available(inst, __func__, s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *inst = (Instance *)c;
    if (!enter_status_query(inst, __func__, value != NULL)) {
        return fmi2Error;
    }
    if (s != fmi2Terminated) {
        return status_not_available(inst, __func__, s);
    }
    *value = fmi2False; /* the model never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    Instance *inst = (Instance *)c;
    if (!enter_status_query(inst, __func__, value != NULL)) {
        return fmi2Error;
    }
    return status_not_available(inst, __func__, s);
}
