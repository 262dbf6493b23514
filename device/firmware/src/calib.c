#include "calib.h"

#include "proto.h"

/* Integer division rounded to nearest, ties away from zero (C's lround; the protocol's rule). */
static int64_t div_round(int64_t num, int64_t den)
{
    if ((num < 0) != (den < 0))
        return -((-num + den / 2) / den);
    return (num + den / 2) / den;
}

int16_t calib_force_mn(const struct calib *c, uint16_t raw)
{
    if (raw < RAW_MIN_VALID || raw >= RAW_MAX_VALID)
        return FORCE_NAN_MN;
    /* mN = 1000 * (raw - offset) / gain, both sides in milli-counts */
    int64_t mn = div_round(((int64_t)raw * 1000 - c->offset_mcounts) * 1000, c->gain_mcounts_per_n);
    if (mn > FORCE_NAN_MN - 1)
        mn = FORCE_NAN_MN - 1; /* 0x7FFF is NaN: never send it as a number */
    if (mn < -32768)
        mn = -32768;
    return (int16_t)mn;
}

uint16_t calib_counts(const struct calib *c, int32_t force_mn)
{
    int64_t counts = div_round((int64_t)c->gain_mcounts_per_n * force_mn +
                                   (int64_t)c->offset_mcounts * 1000, 1000000);
    if (counts < 0)
        return 0;
    return counts > (int64_t)ADC_MAX ? (uint16_t)ADC_MAX : (uint16_t)counts;
}

uint16_t calib_supply_dkpa(uint16_t raw)
{
    return (uint16_t)(((uint32_t)raw * 4000u + ADC_MAX / 2) / ADC_MAX);
}

uint16_t calib_position_um(uint16_t raw)
{
    return (uint16_t)(((uint32_t)raw * STROKE_UM + ADC_MAX / 2) / ADC_MAX);
}

int16_t calib_angle_cdeg(int joint, uint16_t position_um)
{
    static const int64_t range_cdeg[N_JOINTS] = {2000, 1500, 1500, 1000};
    if (joint < 1 || joint > N_JOINTS)
        return 0;
    int64_t s = position_um > STROKE_UM ? STROKE_UM : position_um;
    int64_t S = STROKE_UM;
    /* range * (85 s S + 15 s^2) / (100 S^2) */
    return (int16_t)div_round(range_cdeg[joint - 1] * (85 * s * S + 15 * s * s), 100 * S * S);
}
