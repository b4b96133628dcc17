/* What GuidanceNative.fmu keeps besides its variables (the ModelState of native_instance.h's Core, so in
 * the FMU state): the mode and what initialisation made of the parameters; included by the generated model.h. */
#ifndef GUIDANCE_STATE_H
#define GUIDANCE_STATE_H

#define MAX_WAYPOINTS (STRING_CAP / 4 + 1)   /* a pair takes at least 4 bytes of the String ("x,y;") */

typedef struct {
    int mode;               /* MODE_HEADING, MODE_HEADING_SWITCH, MODE_LOS (guidance.c) */
    double s_corner, y_corner;      /* heading_switch: the corner P_s = (x_switch, y_corner), s_corner along the first leg */
    int n_points;           /* los: the parsed waypoints */
    int leg;                /* los: the active leg (LOSGuidance.leg) */
    double wp[MAX_WAYPOINTS][2];
} ModelState;

#endif
