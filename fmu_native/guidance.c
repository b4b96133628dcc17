/* GuidanceNative.fmu's model: fmu_controller/guidance.py (the reference heading psi_ref and the
 * reference point of the position error) with no Python, for the shared FMI layer (fmi2_native.c).
 *
 * Geometry and control flow, written by hand; each line is the Python's, in the same order and with
 * the same operations, so that the outputs are the Python FMU's bit for bit on the same libm (tests/
 * test_native_guidance.py). The equations, from docs/guidance.md:
 *
 *   heading         psi_ref = psi_d; reference point: the projection on the line through
 *                   (x_start, y_start) along psi_d
 *   heading_switch  eq. (39): psi_ref = psi_d1 for x <= x_switch, psi_d2 for x > x_switch; reference
 *                   point: the nearer of the first leg's half-line up to P_s and the ray from P_s along psi_d2
 *   los             Fossen's lookahead LOS: psi_ref = pi_k + atan2(-e, lookahead), e the cross-track
 *                   error of the active leg k, which advances within acceptance_radius of its end
 *                   waypoint or when the along-track distance passes the leg's end
 *
 * and the waypoint String parsed as parse_waypoints does, with its refusals word for word. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "native_instance.h"

#ifdef __MINGW32__
#define strtod __mingw_strtod   /* correctly rounded, as glibc's strtod and Python's float() */
#endif

#define PI 3.141592653589793     /* numpy.pi, math.pi */

enum { MODE_HEADING, MODE_HEADING_SWITCH, MODE_LOS };
static const char *const MODES[] = {"heading", "heading_switch", "los"};

/* ------------------------------------------------------------------ Python's arithmetic */

/* math.hypot(a, b) of CPython 3.11 (Modules/mathmodule.c, vector_norm for two coordinates): not the C
 * library's hypot, which differs from it in the last bit now and then. */
static double py_hypot(double a, double b) {
    const double T27 = 134217729.0;     /* 2**27 + 1, Veltkamp's splitter */
    double vec[2], max = 0.0, x, t, hi, lo, h, scale, oldcsum, csum = 1.0, frac1 = 0.0, frac2 = 0.0, frac3 = 0.0;
    int i, max_e, found_nan = 0;
    vec[0] = fabs(a); vec[1] = fabs(b);
    for (i = 0; i < 2; i++) {
        found_nan |= isnan(vec[i]);
        if (vec[i] > max) max = vec[i];
    }
    if (isinf(max)) return max;
    if (found_nan) return NAN;
    if (max == 0.0) return max;
    frexp(max, &max_e);
    if (max_e >= -1023) {
        scale = ldexp(1.0, -max_e);
        for (i = 0; i < 2; i++) {
            x = vec[i] * scale;
            t = x * T27;
            hi = t - (t - x);
            lo = x - hi;
            x = hi * hi;
            oldcsum = csum;
            csum += x;
            frac1 += (oldcsum - csum) + x;
            x = 2.0 * hi * lo;
            oldcsum = csum;
            csum += x;
            frac2 += (oldcsum - csum) + x;
            frac3 += lo * lo;
        }
        h = sqrt(csum - 1.0 + (frac1 + frac2 + frac3));
        x = h;
        t = x * T27;
        hi = t - (t - x);
        lo = x - hi;
        x = -hi * hi;
        oldcsum = csum;
        csum += x;
        frac1 += (oldcsum - csum) + x;
        x = -2.0 * hi * lo;
        oldcsum = csum;
        csum += x;
        frac2 += (oldcsum - csum) + x;
        x = -lo * lo;
        oldcsum = csum;
        csum += x;
        frac3 += (oldcsum - csum) + x;
        x = csum - 1.0 + (frac1 + frac2 + frac3);
        return (h + x / (2.0 * h)) / scale;
    }
    for (i = 0; i < 2; i++) {           /* a subnormal max: divide by it instead of scaling */
        x = vec[i] / max;
        x = x * x;
        oldcsum = csum;
        csum += x;
        frac1 += (oldcsum - csum) + x;
    }
    return max * sqrt(csum - 1.0 + frac1);
}

/* ------------------------------------------------------------------ parse_waypoints */

/* The length of the whitespace character at p (str.isspace: ASCII and the Unicode spaces, as UTF-8), or 0. */
static size_t space_at(const char *p) {
    static const char *const WIDE[] = {"\xc2\x85", "\xc2\xa0", "\xe1\x9a\x80", "\xe2\x80\xa8", "\xe2\x80\xa9",
                                       "\xe2\x80\xaf", "\xe2\x81\x9f", "\xe3\x80\x80", NULL};
    const unsigned char c = (unsigned char)*p;
    size_t k;
    if (c == ' ' || (c >= '\t' && c <= '\r') || (c >= 0x1c && c <= 0x1f)) return 1;
    if (c == 0xe2 && (unsigned char)p[1] == 0x80 && (unsigned char)p[2] >= 0x80 && (unsigned char)p[2] <= 0x8a)
        return 3;                       /* U+2000 .. U+200A */
    for (k = 0; WIDE[k]; k++)
        if (strncmp(p, WIDE[k], strlen(WIDE[k])) == 0) return strlen(WIDE[k]);
    return 0;
}

/* str.strip() of s[*b, *e): moves *b and *e inwards past whitespace. */
static void strip(const char *s, size_t *b, size_t *e) {
    size_t k, last = *b, i;
    while (*b < *e && (k = space_at(s + *b)) != 0 && *b + k <= *e) *b += k;
    for (i = *b, last = *b; i < *e;) {  /* the end of the last character that is not whitespace */
        k = space_at(s + i);
        if (k == 0 || i + k > *e) { i++; last = i; } else i += k;
    }
    *e = last;
}

/* s[0 .. n) is word, in any case (ASCII). */
static int is_word(const char *s, size_t n, const char *word) {
    size_t i;
    if (strlen(word) != n) return 0;
    for (i = 0; i < n; i++) {
        char c = s[i] >= 'A' && s[i] <= 'Z' ? (char)(s[i] - 'A' + 'a') : s[i];
        if (c != word[i]) return 0;
    }
    return 1;
}

/* float(text) for an already stripped text: Python's grammar (decimal digits with single underscores
 * between them, a point, an exponent; inf, infinity, nan in any case, signed), then strtod. 0: not a float. */
static int py_float(const char *s, size_t n, double *out) {
    char buf[STRING_CAP];
    size_t i = 0, j = 0, mantissa = 0;
    if (n == 0 || n >= sizeof buf) return 0;
    if (s[i] == '+' || s[i] == '-') buf[j++] = s[i++];
    if (is_word(s + i, n - i, "inf") || is_word(s + i, n - i, "infinity")) {
        *out = buf[0] == '-' ? -INFINITY : INFINITY;
        return 1;
    }
    if (is_word(s + i, n - i, "nan")) {
        *out = NAN;
        return 1;
    }
#define DIGITPART(count) do { \
        while (i < n && s[i] >= '0' && s[i] <= '9') { \
            buf[j++] = s[i++]; (count)++; \
            if (i + 1 < n && s[i] == '_' && s[i + 1] >= '0' && s[i + 1] <= '9') i++; \
        } } while (0)
    DIGITPART(mantissa);
    if (i < n && s[i] == '.') {
        buf[j++] = s[i++];
        DIGITPART(mantissa);
    }
    if (mantissa == 0) return 0;        /* "", ".", "e5" */
    if (i < n && (s[i] == 'e' || s[i] == 'E')) {
        size_t exponent = 0;
        buf[j++] = s[i++];
        if (i < n && (s[i] == '+' || s[i] == '-')) buf[j++] = s[i++];
        DIGITPART(exponent);
        if (exponent == 0) return 0;
    }
#undef DIGITPART
    if (i != n) return 0;               /* anything else left: "1_", "1__0", "0x1", "1,5" */
    buf[j] = '\0';
    *out = strtod(buf, NULL);
    return 1;
}

/* parse_waypoints(text, "waypoints") into in->c.m.wp; 0 with its ValueError's message in out. */
static int parse_waypoints(Instance *in, char *out, size_t n) {
    const char *text = in->c.s[VARS[VR_waypoints].slot];
    char *shown = (char *)malloc(4 * STRING_CAP + 3), *pair = (char *)malloc(4 * STRING_CAP + 3);
    size_t b = 0, e = strlen(text), start, end;
    int count = 0, ok = 0;
    ModelState *m = &in->c.m;
    if (shown == NULL || pair == NULL) {
        snprintf(out, n, "waypoints: out of memory");
        goto done;
    }
    py_repr_str(text, shown, 4 * STRING_CAP + 3);
    strip(text, &b, &e);
    if (b == e) {
        snprintf(out, n, "waypoints = %s: give at least two 'x,y' pairs separated by ';', e.g. '0,0; 0,-50; 40,0'",
                 shown);
        goto done;
    }
    while (b < e && text[b] == ';') b++;    /* .strip(";") */
    while (e > b && text[e - 1] == ';') e--;
    for (start = b;; start = end + 1) {     /* .split(";") */
        size_t pb, pe, comma, xb, xe, yb, ye;
        double xy[2];
        const char *bad = NULL;
        for (end = start; end < e && text[end] != ';'; end++) {}
        pb = start; pe = end;
        strip(text, &pb, &pe);
        {   /* repr(pair.strip()) */
            char piece[STRING_CAP];
            memcpy(piece, text + pb, pe - pb);
            piece[pe - pb] = '\0';
            py_repr_str(piece, pair, 4 * STRING_CAP + 3);
        }
        for (comma = start; comma < end && text[comma] != ','; comma++) {}
        if (comma == end || memchr(text + comma + 1, ',', end - comma - 1) != NULL) bad = "is not an 'x,y' pair";
        else {
            xb = start; xe = comma; yb = comma + 1; ye = end;
            strip(text, &xb, &xe);
            strip(text, &yb, &ye);
            if (!py_float(text + xb, xe - xb, &xy[0]) || !py_float(text + yb, ye - yb, &xy[1])) bad = "is not numeric";
            else if (!isfinite(xy[0]) || !isfinite(xy[1])) bad = "is not finite";
        }
        if (bad != NULL) {
            snprintf(out, n, "waypoints = %s: waypoint #%d %s %s", shown, count + 1, pair, bad);
            goto done;
        }
        if (count >= MAX_WAYPOINTS) {       /* (cannot happen: STRING_CAP bounds the pairs) */
            snprintf(out, n, "waypoints: more than %d waypoints", MAX_WAYPOINTS);
            goto done;
        }
        m->wp[count][0] = xy[0];
        m->wp[count][1] = xy[1];
        count++;
        if (end >= e) break;
    }
    if (count < 2) {
        snprintf(out, n, "waypoints = %s: at least two waypoints are needed, got %d", shown, count);
        goto done;
    }
    for (m->n_points = 0; m->n_points < count - 1; m->n_points++) {
        int k = m->n_points;
        if (py_hypot(m->wp[k + 1][0] - m->wp[k][0], m->wp[k + 1][1] - m->wp[k][1]) <= 0) {
            snprintf(out, n, "waypoints = %s: waypoints #%d and #%d coincide (zero-length leg)", shown, k + 1, k + 2);
            goto done;
        }
    }
    m->n_points = count;
    ok = 1;
done:
    free(shown);
    free(pair);
    return ok;
}

/* ------------------------------------------------------------------ the modes */

/* _output: psi_ref wrapped, the reference point and the distance to it. */
static void publish(Instance *in, double psi_ref, double x, double y, double x_ref, double y_ref) {
    double *v = in->c.v;
    v[VR_psi_ref] = py_ssa(psi_ref);
    v[VR_x_ref] = x_ref;
    v[VR_y_ref] = y_ref;
    v[VR_position_error] = py_hypot(x - x_ref, y - y_ref);
}

/* _project_line: the point of the line through (x0, y0) along heading closest to (x, y), along-track >= s_min. */
static void project_line(double x, double y, double x0, double y0, double heading, double s_min, double *xr,
                         double *yr) {
    double c = cos(heading), s = sin(heading), along = (x - x0) * c + (y - y0) * s;
    if (s_min > along) along = s_min;   /* max(along, s_min) */
    *xr = x0 + along * c;
    *yr = y0 + along * s;
}

/* LOSGuidance._leg_frame: leg k's angle pi_k, along-track s and cross-track e of (x, y), and its length. */
static void leg_frame(const ModelState *m, int k, double x, double y, double *angle, double *along, double *cross,
                      double *length) {
    double xk = m->wp[k][0], yk = m->wp[k][1], xn = m->wp[k + 1][0], yn = m->wp[k + 1][1], c, s;
    *angle = atan2(yn - yk, xn - xk);
    c = cos(*angle);
    s = sin(*angle);
    *along = (x - xk) * c + (y - yk) * s;
    *cross = -(x - xk) * s + (y - yk) * c;
    *length = py_hypot(xn - xk, yn - yk);
}

/* The outputs for the position (x, y) (each guidance's update); LOS may advance its leg. */
static void update(Instance *in) {
    const double *v = in->c.v;
    ModelState *m = &in->c.m;
    double x = v[VR_x], y = v[VR_y], xr, yr;
    if (m->mode == MODE_HEADING) {                  /* HeadingGuidance.update */
        project_line(x, y, v[VR_x_start], v[VR_y_start], v[VR_psi_d], -INFINITY, &xr, &yr);
        publish(in, v[VR_psi_d], x, y, xr, yr);
    } else if (m->mode == MODE_HEADING_SWITCH) {    /* HeadingSwitchGuidance.update: eq. (39) */
        double psi_ref = x <= v[VR_x_switch] ? v[VR_psi_d1] : v[VR_psi_d2];
        double c1 = cos(v[VR_psi_d1]), s1 = sin(v[VR_psi_d1]), p1[2], p2[2];
        double along1 = (x - v[VR_x_start]) * c1 + (y - v[VR_y_start]) * s1;
        if (m->s_corner < along1) along1 = m->s_corner;   /* min(along1, s_corner) */
        p1[0] = v[VR_x_start] + along1 * c1;
        p1[1] = v[VR_y_start] + along1 * s1;
        project_line(x, y, v[VR_x_switch], m->y_corner, v[VR_psi_d2], 0.0, &p2[0], &p2[1]);
        if (py_hypot(x - p2[0], y - p2[1]) < py_hypot(x - p1[0], y - p1[1])) { xr = p2[0]; yr = p2[1]; }
        else { xr = p1[0]; yr = p1[1]; }            /* min((p1, p2), key=distance): p1 on a tie */
        publish(in, psi_ref, x, y, xr, yr);
    } else {                                        /* LOSGuidance.update */
        double angle, along, cross, length;
        while (m->leg < m->n_points - 2) {
            double xn = m->wp[m->leg + 1][0], yn = m->wp[m->leg + 1][1];
            leg_frame(m, m->leg, x, y, &angle, &along, &cross, &length);
            if (py_hypot(x - xn, y - yn) < v[VR_acceptance_radius] || along >= length) m->leg++;
            else break;
        }
        leg_frame(m, m->leg, x, y, &angle, &along, &cross, &length);
        xr = m->wp[m->leg][0] + along * cos(angle);
        yr = m->wp[m->leg][1] + along * sin(angle);
        publish(in, angle + atan2(-cross, v[VR_lookahead]), x, y, xr, yr);
    }
}

/* ------------------------------------------------------------------ the FMI layer's hooks */

static fmi2Status nonfinite_output(Instance *in, const char *where) {
    int vr = first_nonfinite_output(in);
    char r[40];
    if (vr < 0) return fmi2OK;
    py_repr(in->c.v[vr], r, sizeof r);
    return fail(in, "%s failed: output %s = %s is not finite", where, VARS[vr].name, r);
}

/* Guidance.on_exit_initialization (SafeSlave.fmi_exit_initialization around it): parameters and inputs
 * checked, make_guidance's checks, the outputs of the initial position. */
fmi2Status model_initialise(Instance *in) {
    char reason[FAILURE_LEN], r[40];
    const double *v = in->c.v;
    ModelState *m = &in->c.m;
    const char *mode = in->c.s[VARS[VR_mode].slot];
    memset(m, 0, sizeof *m);
    if (first_refused(in, CAUS_PARAMETER, reason, sizeof reason) || first_refused(in, CAUS_INPUT, reason, sizeof reason))
        return fail(in, "initialisation failed: %s", reason);
    for (m->mode = MODE_HEADING; m->mode < MODE_LOS && strcmp(mode, MODES[m->mode]) != 0; m->mode++) {}
    if (m->mode == MODE_HEADING_SWITCH) {
        if (!(cos(v[VR_psi_d1]) > 1e-9)) {
            py_repr(v[VR_psi_d1], r, sizeof r);
            return fail(in, "initialisation failed: psi_d1 = %s rad: the first leg must head towards +x "
                        "(cos(psi_d1) > 0) to reach x = x_switch", r);
        }
        m->s_corner = (v[VR_x_switch] - v[VR_x_start]) / cos(v[VR_psi_d1]);   /* the corner P_s */
        m->y_corner = v[VR_y_start] + m->s_corner * sin(v[VR_psi_d1]);
    } else if (m->mode == MODE_LOS) {
        if (!parse_waypoints(in, reason, sizeof reason)) return fail(in, "initialisation failed: %s", reason);
        if (!(v[VR_lookahead] > 0)) {
            py_repr(v[VR_lookahead], r, sizeof r);
            return fail(in, "initialisation failed: lookahead = %s m must be > 0", r);
        }
        if (v[VR_acceptance_radius] < 0) {
            py_repr(v[VR_acceptance_radius], r, sizeof r);
            return fail(in, "initialisation failed: acceptance_radius = %s m must be >= 0", r);
        }
        m->leg = 0;
    }
    update(in);
    return nonfinite_output(in, "initialisation");
}

/* One step: the outputs from the inputs set for it (the guidance has no dynamics; h does not matter). */
fmi2Status model_step(Instance *in, double t, double h) {
    char reason[FAILURE_LEN], rt[40], rh[40], where[64];
    fmi2Status status;
    if (!(h > 0.0 && h < INFINITY && t > -INFINITY && t < INFINITY)) {   /* fmu_common.fmi2: NaN fails it too */
        py_repr(t, rt, sizeof rt);
        py_repr(h, rh, sizeof rh);
        log_msg(in, fmi2Error, "fmi2DoStep at t = %s: the communication step size %s must be finite and > 0 (and "
                "the time finite); nothing was done", rt, rh);
        return fmi2Error;
    }
    if (first_refused(in, CAUS_INPUT, reason, sizeof reason)) return refuse_step(in, t, reason);
    in->c.refused = 0;
    update(in);
    py_repr(t, rt, sizeof rt);
    snprintf(where, sizeof where, "step at t = %s", rt);
    status = nonfinite_output(in, where);
    if (status == fmi2OK) in->c.last_time = t + h;
    return status;
}
