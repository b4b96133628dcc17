/* Messages and the input policy of the native FMUs, worded as fmu_common/slave.py and
 * fmu_common/fmi2.py word them: a value as Python's repr() prints it, the reason a value is refused,
 * a refused step. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "native_instance.h"

/* ------------------------------------------------------------------ messages */

/* repr() of a Python float: the shortest digits that round-trip, in Python's notation
 * (positional for 1e-4 <= |v| < 1e16, else d.ddde+XX). */
void py_repr(double v, char *out, size_t n) {
    char tmp[40], digits[24], body[64];
    int p, nd = 0, e, decpt, i, j = 0;
    const char *s;
    if (isnan(v)) { snprintf(out, n, "nan"); return; }
    if (isinf(v)) { snprintf(out, n, v > 0 ? "inf" : "-inf"); return; }
    for (p = 1; p <= 17; p++) {
        snprintf(tmp, sizeof tmp, "%.*e", p - 1, v);
        if (strtod(tmp, NULL) == v) break;
    }
    s = tmp[0] == '-' ? tmp + 1 : tmp;
    for (; *s && *s != 'e'; s++)
        if (*s >= '0' && *s <= '9') digits[nd++] = *s;
    digits[nd] = '\0';
    e = atoi(s + 1);
    decpt = e + 1;              /* v = 0.digits * 10^decpt */
    if (decpt > -4 && decpt <= 16) {
        if (decpt <= 0) {
            body[j++] = '0'; body[j++] = '.';
            for (i = 0; i < -decpt; i++) body[j++] = '0';
            for (i = 0; i < nd; i++) body[j++] = digits[i];
        } else {
            for (i = 0; i < decpt; i++) body[j++] = i < nd ? digits[i] : '0';
            body[j++] = '.';
            if (decpt >= nd) body[j++] = '0';
            for (i = decpt; i < nd; i++) body[j++] = digits[i];
        }
        body[j] = '\0';
    } else {
        snprintf(body, sizeof body, "%c%s%se%c%02d", digits[0], nd > 1 ? "." : "", digits + 1, e < 0 ? '-' : '+',
                 e < 0 ? -e : e);
    }
    snprintf(out, n, "%s%s", tmp[0] == '-' ? "-" : "", body);
}

/* The code point of the UTF-8 sequence at p and its length in *len; -1 (length 1) for a byte that does not
 * start a valid sequence. */
static long utf8_at(const unsigned char *p, int *len) {
    long c;
    int n, i;
    if (p[0] < 0x80) { *len = 1; return p[0]; }
    n = p[0] >= 0xf0 && p[0] <= 0xf4 ? 4 : p[0] >= 0xe0 ? 3 : p[0] >= 0xc2 && p[0] < 0xe0 ? 2 : 0;
    *len = 1;
    if (n == 0) return -1;
    c = p[0] & (0x7f >> n);
    for (i = 1; i < n; i++) {
        if ((p[i] & 0xc0) != 0x80) return -1;
        c = (c << 6) | (p[i] & 0x3f);
    }
    if ((n == 3 && c < 0x800) || (n == 4 && (c < 0x10000 || c > 0x10ffff)) || (c >= 0xd800 && c <= 0xdfff)) return -1;
    *len = n;
    return c;
}

/* str.isprintable() of a character beyond ASCII, for the ones a text may hold by accident: the C1 controls,
 * the Unicode spaces and separators, the format characters of general punctuation, private use, the BOM.
 * (Python's full table also has the rarer format characters and every unassigned code point.) */
static int printable(long c) {
    return !((c >= 0x80 && c <= 0xa0) || c == 0xad || c == 0x61c || c == 0x1680 || c == 0x180e
             || (c >= 0x2000 && c <= 0x200f) || (c >= 0x2028 && c <= 0x202f) || (c >= 0x205f && c <= 0x206f)
             || c == 0x3000 || (c >= 0xe000 && c <= 0xf8ff) || c == 0xfeff || (c >= 0xfff9 && c <= 0xfffb)
             || c == 0xfffe || c == 0xffff || c >= 0xf0000);
}

/* repr() of a Python str: quoted with ' (with " when it holds a ' and no "), backslash escapes for the
 * quote, \\, \t, \n, \r, the other ASCII control characters (\xNN) and the characters beyond ASCII that
 * are not printable (\xNN, \uNNNN, \UNNNNNNNN); the others copied as they are (UTF-8). A byte that is not
 * UTF-8 is copied too (Python's str has none). Truncated to n - 1 bytes. */
void py_repr_str(const char *s, char *out, size_t n) {
    char quote = strchr(s, '\'') != NULL && strchr(s, '"') == NULL ? '"' : '\'';
    char esc[16];
    size_t j = 0, k;
    const unsigned char *p;
    long c;
    int len;
    if (n < 2) { if (n) out[0] = '\0'; return; }
    out[j++] = quote;
    for (p = (const unsigned char *)s; *p && j < n - 1; p += len) {
        c = utf8_at(p, &len);
        if (*p == '\\' || *p == (unsigned char)quote) snprintf(esc, sizeof esc, "\\%c", *p);
        else if (*p == '\t') snprintf(esc, sizeof esc, "\\t");
        else if (*p == '\n') snprintf(esc, sizeof esc, "\\n");
        else if (*p == '\r') snprintf(esc, sizeof esc, "\\r");
        else if (*p < 0x20 || *p == 0x7f) snprintf(esc, sizeof esc, "\\x%02x", *p);
        else if (c >= 0x80 && !printable(c))
            snprintf(esc, sizeof esc, c < 0x100 ? "\\x%02lx" : c < 0x10000 ? "\\u%04lx" : "\\U%08lx", c);
        else { memcpy(esc, p, (size_t)len); esc[len] = '\0'; }
        for (k = 0; esc[k] && j < n - 1; k++) out[j++] = esc[k];
    }
    if (j < n - 1) out[j++] = quote;
    out[j] = '\0';
}

/* Log through the host's callback. FMI 2.0 defines the message as a printf format, so every '%' is
 * written as "%%". Messages with status fmi2OK only with logging on; warnings and errors always. */
void log_msg(const Instance *in, fmi2Status status, const char *fmt, ...) {
    char text[8192], escaped[16384];
    const char *category = status == fmi2OK ? "logAll" : status == fmi2Warning ? "logStatusWarning"
                         : status == fmi2Discard ? "logStatusDiscard" : status == fmi2Error ? "logStatusError"
                         : "logStatusFatal";
    size_t i, j = 0;
    va_list args;
    if (in == NULL || in->logger == NULL || (status == fmi2OK && !in->logging_on)) return;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    for (i = 0; text[i] && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    in->logger(in->env, in->name, status, category, "[%s] %s", in->name, escaped);
}

/* Latch a failure: every later step is refused with it. */
fmi2Status fail(Instance *in, const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    vsnprintf(in->c.failure, FAILURE_LEN, fmt, args);
    va_end(args);
    log_msg(in, fmi2Error, "%s", in->c.failure);
    return fmi2Error;
}

/* auv_model.model.ssa: (angle + pi) % (2 pi) - pi with Python's (NumPy's) remainder, in [-pi, pi). */
double py_ssa(double angle) {
    double a = angle + 3.141592653589793, b = 2.0 * 3.141592653589793, mod = fmod(a, b);
    if (mod != 0.0) {
        if ((b < 0) != (mod < 0)) mod += b;
    } else {
        mod = copysign(0.0, b);
    }
    return mod - 3.141592653589793;   /* numpy.pi */
}

/* ------------------------------------------------------------------ the input policy */

/* Why the value of variable vr is refused (SafeSlave.refusal: not finite, outside its declared range,
 * outside the parameters that bound it, beyond its plausibility limit), or 0 when it is acceptable. */
int refusal(const Instance *in, fmi2ValueReference vr, char *out, size_t n) {
    const VarInfo *vi = &VARS[vr];
    double v = in->c.v[vr];
    char r[40];
    if (vi->type == VAR_STRING && vi->check == CHECK_CHOICES) {   /* "mode = 'x' is not one of 'a', 'b'" */
        const char *const *c;
        const char *value = in->c.s[vi->slot];
        size_t k;
        for (c = vi->choices; *c; c++)
            if (strcmp(*c, value) == 0) return 0;
        snprintf(out, n, "%s = ", vi->name);
        k = strlen(out);
        py_repr_str(value, out + k, n - k);
        k = strlen(out);
        for (c = vi->choices; *c && k + 1 < n; c++) {
            snprintf(out + k, n - k, "%s", c == vi->choices ? " is not one of " : ", ");
            k = strlen(out);
            py_repr_str(*c, out + k, n - k);
            k = strlen(out);
        }
        return 1;
    }
    if ((vi->type != VAR_REAL && vi->type != VAR_INTEGER) || vi->check == CHECK_NONE) return 0;
    if (vi->lo <= v && v <= vi->hi) {    /* false for NaN */
        double lo = vi->min_param >= 0 ? in->c.v[vi->min_param] : -INFINITY;
        double hi = vi->max_param >= 0 ? in->c.v[vi->max_param] : INFINITY;
        char a[40] = "None", b[40] = "None";
        if (lo <= v && v <= hi) return 0;
        py_repr(v, r, sizeof r);
        if (vi->type == VAR_INTEGER) snprintf(r, sizeof r, "%.0f", v);   /* Python's repr of an int */
        if (vi->min_param >= 0) py_repr(lo, a, sizeof a);
        if (vi->max_param >= 0) py_repr(hi, b, sizeof b);
        snprintf(out, n, "%s = %s is outside [%s, %s] = [%s, %s]%s", vi->name, r,
                 vi->min_param >= 0 ? VARS[vi->min_param].name : "None",
                 vi->max_param >= 0 ? VARS[vi->max_param].name : "None", a, b, vi->unit);
        return 1;
    }
    py_repr(v, r, sizeof r);
    if (vi->type == VAR_INTEGER) snprintf(r, sizeof r, "%.0f", v);
    if (!isfinite(v)) snprintf(out, n, "%s = %s is not finite", vi->name, r);
    else if (vi->check == CHECK_RANGE) snprintf(out, n, "%s = %s is outside its range %s", vi->name, r, vi->bound);
    else if (vi->check == CHECK_LIMIT) snprintf(out, n, "%s = %s is beyond its plausibility limit %s", vi->name, r, vi->bound);
    else return 0;
    return 1;
}

/* The reason of the first refused variable of this causality, in declaration order. Inputs as
 * SafeSlave._input_refusal: one comparison with the declared bounds per input, the reason worded only
 * on failure (the parameters that bound an input are the subclass's to check: plant_step.c);
 * parameters as SafeSlave.first_refused: every check. */
int first_refused(const Instance *in, Causality causality, char *out, size_t n) {
    fmi2ValueReference vr;
    char reason[400];
    for (vr = 0; vr < N_VARS; vr++) {
        const VarInfo *vi = &VARS[vr];
        if (vi->causality == causality
            && (causality != CAUS_INPUT || !(vi->lo <= in->c.v[vr] && in->c.v[vr] <= vi->hi))
            && refusal(in, vr, reason, sizeof reason)) {
            snprintf(out, n, "%s%s", causality == CAUS_INPUT ? "input " : "", reason);
            return 1;
        }
    }
    return 0;
}

/* The first Real output that is not finite (a step must not leave one: fmi2Error), or -1. */
int first_nonfinite_output(const Instance *in) {
    int vr;
    for (vr = 0; vr < N_VARS; vr++)
        if (VARS[vr].causality == CAUS_OUTPUT && VARS[vr].type == VAR_REAL && !isfinite(in->c.v[vr])) return vr;
    return -1;
}

/* A step refused for a bad input (fmu_common.fmi2): fmi2Discard, state unchanged; the same step asked
 * again with the input still refused, fmi2Error (no host retries forever). */
fmi2Status refuse_step(Instance *in, double t, const char *reason) {
    char rt[40];
    py_repr(t, rt, sizeof rt);
    if (in->c.refused && in->c.refused_at == t) {
        log_msg(in, fmi2Error, "step at t = %s refused again, state unchanged: %s (the input is still refused: "
                "fix it, or reset or restore the FMU)", rt, reason);
        return fmi2Error;
    }
    in->c.refused = 1;
    in->c.refused_at = t;
    log_msg(in, fmi2Discard, "step at t = %s refused, state unchanged: %s", rt, reason);
    return fmi2Discard;
}
