/*
 * pamarm._step_core: the Python side of PamArmEnv.step, in C.
 *
 * The arm's physics takes about 5.5 us per env step; packaging the step's result for
 * gymnasium in Python (allocating the output, slicing the observation, building the info
 * dict and the state view) took another 1.5 us of it. Here that packaging is a few C
 * calls: StepCore.step takes the action, calls the compiled numba step (pamarm.envs.kernels,
 * through its C entry point) and returns gymnasium's (observation, reward, terminated,
 * truncated, info) tuple, with the same arrays and values the Python path builds.
 *
 * StepCore.step returns None, having changed nothing, whenever the Python path must act:
 * an action that is not a 1-D float32 or float64 array of nu numbers in native byte order
 * (Python converts it), a NaN or infinite voltage (Python raises), or a spent block of
 * sensor noise (Python draws the next from the env's np_random). So every error message
 * and every conversion stays in one place, envs/pam_arm.py.
 *
 * StateViewBase holds the two fields of pamarm.StateView (the output array and the state's
 * layout), so that the view can be made here without running Python's __init__.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <structmember.h>
#include <stdint.h>
#include <string.h>

#define NPY_NO_DEPRECATED_API NPY_1_23_API_VERSION
#include <numpy/arrayobject.h>

#define MAX_NU 4

/* pamarm.envs.kernels.raw_step: env_step on raw pointers (action, nu, buffer, size, out, size). */
typedef int64_t (*raw_step_t)(double *, int64_t, double *, int64_t, double *, int64_t);

static PyObject *key_state, *key_action_clipped, *key_tracking_error;

/* --- StateViewBase ------------------------------------------------------------------------ */

typedef struct {
    PyObject_HEAD
    PyObject *buffer;
    PyObject *layout;
} ViewObject;

static int view_traverse(ViewObject *self, visitproc visit, void *arg) {
    Py_VISIT(self->buffer);
    Py_VISIT(self->layout);
    return 0;
}

static int view_clear(ViewObject *self) {
    Py_CLEAR(self->buffer);
    Py_CLEAR(self->layout);
    return 0;
}

static void view_dealloc(ViewObject *self) {
    PyObject_GC_UnTrack(self);
    view_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *view_new(PyTypeObject *type, PyObject *args, PyObject *kwargs) {
    static char *names[] = {"buffer", "layout", NULL};
    PyObject *buffer, *layout;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "OO:StateView", names, &buffer, &layout)) return NULL;
    ViewObject *self = (ViewObject *)type->tp_alloc(type, 0);
    if (self == NULL) return NULL;
    Py_INCREF(buffer);
    Py_INCREF(layout);
    self->buffer = buffer;
    self->layout = layout;
    return (PyObject *)self;
}

static PyMemberDef view_members[] = {
    {"_buffer", T_OBJECT_EX, offsetof(ViewObject, buffer), READONLY, "the array the state vector sits in"},
    {"_layout", T_OBJECT_EX, offsetof(ViewObject, layout), READONLY, "where in it (a StateLayout)"},
    {NULL},
};

static PyTypeObject ViewBaseType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "pamarm._step_core.StateViewBase",
    .tp_basicsize = sizeof(ViewObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_BASETYPE | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "The fields of pamarm.StateView: StateViewBase(buffer, layout).",
    .tp_new = view_new,
    .tp_dealloc = (destructor)view_dealloc,
    .tp_traverse = (traverseproc)view_traverse,
    .tp_clear = (inquiry)view_clear,
    .tp_members = view_members,
};

/* --- StepCore ----------------------------------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    PyObject *buffer;        /* the env's workspace buffer (float64, C-contiguous), kept alive */
    PyObject *layout;        /* the StateLayout every step's view gets */
    PyTypeObject *view_type; /* pamarm.StateView, a subclass of StateViewBase */
    raw_step_t raw_step;
    double *buffer_data;
    npy_intp buffer_size, out_size, n_obs, error_at, reward_at;
    int64_t nu;
    int tracking;
} CoreObject;

static int core_traverse(CoreObject *self, visitproc visit, void *arg) {
    Py_VISIT(self->buffer);
    Py_VISIT(self->layout);
    Py_VISIT(self->view_type);
    return 0;
}

static int core_clear(CoreObject *self) {
    Py_CLEAR(self->buffer);
    Py_CLEAR(self->layout);
    Py_CLEAR(self->view_type);
    return 0;
}

static void core_dealloc(CoreObject *self) {
    PyObject_GC_UnTrack(self);
    core_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *core_new(PyTypeObject *type, PyObject *args, PyObject *kwargs) {
    static char *names[] = {"raw_step", "buffer", "nu", "out_size", "n_obs", "error_at", "reward_at",
                            "layout", "view_type", "tracking", NULL};
    unsigned long long raw_step;
    PyObject *buffer, *layout, *view_type;
    long long nu;
    Py_ssize_t out_size, n_obs, error_at, reward_at;
    int tracking;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "KOLnnnnOOp:StepCore", names, &raw_step, &buffer, &nu, &out_size,
                                     &n_obs, &error_at, &reward_at, &layout, &view_type, &tracking))
        return NULL;
    if (raw_step == 0) {
        PyErr_SetString(PyExc_ValueError, "raw_step must be the address of pamarm.envs.kernels.raw_step");
        return NULL;
    }
    if (!PyArray_Check(buffer) || PyArray_TYPE((PyArrayObject *)buffer) != NPY_FLOAT64 ||
        PyArray_NDIM((PyArrayObject *)buffer) != 1 || !PyArray_IS_C_CONTIGUOUS((PyArrayObject *)buffer) ||
        !PyArray_ISWRITEABLE((PyArrayObject *)buffer)) {
        PyErr_SetString(PyExc_ValueError, "buffer must be a writable, C-contiguous 1-D float64 array");
        return NULL;
    }
    if (nu < 1 || nu > MAX_NU) {
        PyErr_Format(PyExc_ValueError, "nu must be 1..%d, got %lld", MAX_NU, nu);
        return NULL;
    }
    if (n_obs < 1 || error_at < n_obs || reward_at < error_at + 2 || out_size <= reward_at) {
        PyErr_Format(PyExc_ValueError, "inconsistent output layout: n_obs %zd, error_at %zd, reward_at %zd, out_size %zd",
                     n_obs, error_at, reward_at, out_size);
        return NULL;
    }
    if (!PyType_Check(view_type) || !PyType_IsSubtype((PyTypeObject *)view_type, &ViewBaseType)) {
        PyErr_SetString(PyExc_TypeError, "view_type must be a subclass of pamarm._step_core.StateViewBase");
        return NULL;
    }
    CoreObject *self = (CoreObject *)type->tp_alloc(type, 0);
    if (self == NULL) return NULL;
    Py_INCREF(buffer);
    Py_INCREF(layout);
    Py_INCREF(view_type);
    self->buffer = buffer;
    self->layout = layout;
    self->view_type = (PyTypeObject *)view_type;
    self->raw_step = (raw_step_t)(uintptr_t)raw_step;
    self->buffer_data = (double *)PyArray_DATA((PyArrayObject *)buffer);
    self->buffer_size = PyArray_SIZE((PyArrayObject *)buffer);
    self->out_size = out_size;
    self->n_obs = n_obs;
    self->error_at = error_at;
    self->reward_at = reward_at;
    self->nu = nu;
    self->tracking = tracking;
    return (PyObject *)self;
}

/* The action as nu doubles, or 0 when it is not a native-order float32/float64 vector of nu. */
static int read_action(PyObject *action, int64_t nu, double *out) {
    if (!PyArray_Check(action)) return 0;
    PyArrayObject *array = (PyArrayObject *)action;
    if (PyArray_NDIM(array) != 1 || PyArray_DIM(array, 0) != nu || !PyArray_ISNOTSWAPPED(array)) return 0;
    const char *data = PyArray_BYTES(array);
    npy_intp stride = PyArray_STRIDE(array, 0);
    switch (PyArray_TYPE(array)) {
    case NPY_FLOAT32:
        for (int64_t i = 0; i < nu; i++) {
            float value;
            memcpy(&value, data + i * stride, sizeof value);
            out[i] = (double)value;
        }
        return 1;
    case NPY_FLOAT64:
        for (int64_t i = 0; i < nu; i++) memcpy(&out[i], data + i * stride, sizeof out[i]);
        return 1;
    default:
        return 0;
    }
}

/* A float64 view of base[start:start + n], as base[start:start + n] would give. */
static PyObject *view_of(PyObject *base, npy_intp start, npy_intp n) {
    PyArray_Descr *descr = PyArray_DescrFromType(NPY_FLOAT64);
    double *data = (double *)PyArray_DATA((PyArrayObject *)base) + start;
    PyObject *view = PyArray_NewFromDescr(&PyArray_Type, descr, 1, &n, NULL, data, NPY_ARRAY_CARRAY, NULL);
    if (view == NULL) return NULL;
    Py_INCREF(base);
    if (PyArray_SetBaseObject((PyArrayObject *)view, base) < 0) { /* it released base */
        Py_DECREF(view);
        return NULL;
    }
    return view;
}

static PyObject *core_step(CoreObject *self, PyObject *action) {
    double voltages[MAX_NU];
    if (!read_action(action, self->nu, voltages)) Py_RETURN_NONE;
    PyObject *out = PyArray_SimpleNew(1, &self->out_size, NPY_FLOAT64);
    if (out == NULL) return NULL;
    double *values = (double *)PyArray_DATA((PyArrayObject *)out);
    int64_t clipped = self->raw_step(voltages, self->nu, self->buffer_data, self->buffer_size, values, self->out_size);
    if (clipped < 0) { /* nothing changed: the Python path refills the noise, or raises */
        Py_DECREF(out);
        Py_RETURN_NONE;
    }
    PyObject *observation = NULL, *reward = NULL, *info = NULL, *error = NULL, *result = NULL;
    ViewObject *state = NULL;
    if ((observation = view_of(out, 0, self->n_obs)) == NULL) goto done;
    if ((reward = PyFloat_FromDouble(values[self->reward_at])) == NULL) goto done;
    if ((state = (ViewObject *)self->view_type->tp_alloc(self->view_type, 0)) == NULL) goto done;
    Py_INCREF(out);
    Py_INCREF(self->layout);
    state->buffer = out;
    state->layout = self->layout;
    if ((info = PyDict_New()) == NULL) goto done;
    if (PyDict_SetItem(info, key_state, (PyObject *)state) < 0) goto done;
    if (PyDict_SetItem(info, key_action_clipped, clipped > 0 ? Py_True : Py_False) < 0) goto done;
    if (self->tracking) {
        if ((error = view_of(out, self->error_at, 2)) == NULL) goto done;
        if (PyDict_SetItem(info, key_tracking_error, error) < 0) goto done;
    }
    result = PyTuple_Pack(5, observation, reward, Py_False, Py_False, info);
done:
    Py_DECREF(out);
    Py_XDECREF(observation);
    Py_XDECREF(reward);
    Py_XDECREF(state);
    Py_XDECREF(info);
    Py_XDECREF(error);
    return result;
}

static PyMethodDef core_methods[] = {
    {"step", (PyCFunction)core_step, METH_O,
     "step(action) -> (observation, reward, False, False, info), or None if Python must handle the action."},
    {NULL},
};

static PyTypeObject CoreType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "pamarm._step_core.StepCore",
    .tp_basicsize = sizeof(CoreObject),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC,
    .tp_doc = "StepCore(raw_step, buffer, nu, out_size, n_obs, error_at, reward_at, layout, view_type, tracking):\n"
              "one env's step packaged in C (see the module's docstring).",
    .tp_new = core_new,
    .tp_dealloc = (destructor)core_dealloc,
    .tp_traverse = (traverseproc)core_traverse,
    .tp_clear = (inquiry)core_clear,
    .tp_methods = core_methods,
};

/* --- module ------------------------------------------------------------------------------- */

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "pamarm._step_core",
    .m_doc = "PamArmEnv.step's packaging of its result, in C (see pamarm/_step_core.c).",
    .m_size = -1,
};

PyMODINIT_FUNC PyInit__step_core(void) {
    import_array();
    if (PyType_Ready(&ViewBaseType) < 0 || PyType_Ready(&CoreType) < 0) return NULL;
    key_state = PyUnicode_InternFromString("state");
    key_action_clipped = PyUnicode_InternFromString("action_clipped");
    key_tracking_error = PyUnicode_InternFromString("tracking_error");
    if (key_state == NULL || key_action_clipped == NULL || key_tracking_error == NULL) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) return NULL;
    Py_INCREF(&ViewBaseType);
    Py_INCREF(&CoreType);
    if (PyModule_AddObject(m, "StateViewBase", (PyObject *)&ViewBaseType) < 0 ||
        PyModule_AddObject(m, "StepCore", (PyObject *)&CoreType) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
