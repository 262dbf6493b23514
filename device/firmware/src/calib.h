/* Sensor calibrations, in integers (the Cortex-M3 has no FPU): ADC counts -> physical units. */
#ifndef CALIB_H
#define CALIB_H

#include <stdint.h>

/* counts = gain * F[N] + offset (device/calibration.py), in milli-counts so it stays integer */
struct calib {
    int32_t gain_mcounts_per_n;
    int32_t offset_mcounts;
};

#define CALIB_DEFAULT {195298, 837397}
#define RAW_MIN_VALID 200u  /* below: broken or unplugged sensor (device/calibration.py) */
#define RAW_MAX_VALID 4090u /* at or above: saturated (counts as above the ceiling) */
#define ADC_MAX 4095u
#define STROKE_UM 45000u

/* Whole mN, rounded to nearest (ties away from zero); FORCE_NAN_MN outside the valid range. */
int16_t calib_force_mn(const struct calib *c, uint16_t raw);
/* The inverse (for the simulated plant): force -> counts, rounded and clipped to 0..4095. */
uint16_t calib_counts(const struct calib *c, int32_t force_mn);
/* Supply gauge: 0..3.3 V = 0..400 kPa -> 0.1 kPa. */
uint16_t calib_supply_dkpa(uint16_t raw);
/* Stroke potentiometer: 0..3.3 V = 0..45 mm -> 0.001 mm. */
uint16_t calib_position_um(uint16_t raw);
/* The keel kinematics of device/geometry.py: theta = range * (0.85 u + 0.15 u^2), u = s/45 mm. */
int16_t calib_angle_cdeg(int joint, uint16_t position_um);

#endif
