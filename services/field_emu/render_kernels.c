/* The emulated camera's per-pixel steps for the windows redrawn every frame
 * (render.py): blending anti-aliased discs and lighting plus sensor noise.
 *
 * Each computes exactly what the numpy / OpenCV expression it replaces computes
 * (the same float operations in the same order; OpenCV's multiply rounds to nearest,
 * ties to even; its 2x area resize of uint8 rounds (a + b + c + d + 2) >> 2), in one
 * pass instead of several over temporaries.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "render_kernels.h"

#ifdef __SSE2__
#include <emmintrin.h>
#endif

static inline int clamp_u8(int value)
{
    return value < 0 ? 0 : value > 255 ? 255 : value;
}

/* x rounded to the nearest integer, ties to even (the default rounding mode, as
 * OpenCV's cvRound), for |x| < 2^22: adding 1.5 * 2^23 leaves no fraction bits. Unlike
 * lrintf it lets the compiler vectorise the loop. */
static inline float round_to_even(float x)
{
    const float shift = 12582912.0f;
    return (x + shift) - shift;
}

void blend_coverage(uint8_t *canvas, int width, int height, ptrdiff_t canvas_row_bytes,
                    const float *coverage, int size, int u0, int v0,
                    float blue, float green, float red)
{
    const float colour[3] = {blue, green, red};
    const int a0 = u0 < 0 ? 0 : u0, a1 = u0 + size > width ? width : u0 + size;
    const int b0 = v0 < 0 ? 0 : v0, b1 = v0 + size > height ? height : v0 + size;
    for (int v = b0; v < b1; v++) {
        uint8_t *p = canvas + v * canvas_row_bytes + 3 * (ptrdiff_t)a0;
        const float *a = coverage + (ptrdiff_t)(v - v0) * size + (a0 - u0);
        for (int u = a0; u < a1; u++, p += 3, a++) {
            if (*a == 0.0f)
                continue;  /* p + 0 * (c - p) + 0.5 truncates back to p */
            for (int c = 0; c < 3; c++) {
                float value = (float)p[c];
                value += *a * (colour[c] - value);
                p[c] = (uint8_t)(value + 0.5f);
            }
        }
    }
}

/* One row of expose: count values, none of the arrays overlapping. With SSE2, 16 values at a
 * time: the same float products and rounding, then int16 saturating steps that give the same
 * clamps (a value clamped to int16 and then to 0..255 is the value clamped to 0..255; a sum
 * clamped to int16 and then packed to 0..255 is the sum clamped to 0..255). */
static inline void expose_row(const uint8_t *restrict l, const float *restrict g, const int16_t *restrict n,
                              uint8_t *restrict o, int count)
{
    int k = 0;
#ifdef __SSE2__
    const __m128i zero = _mm_setzero_si128(), top = _mm_set1_epi16(255);
    const __m128 shift = _mm_set1_ps(12582912.0f);   /* round_to_even's */
    for (; k + 16 <= count; k += 16) {
        const __m128i bytes = _mm_loadu_si128((const __m128i *)(l + k));
        const __m128i words[2] = {_mm_unpacklo_epi8(bytes, zero), _mm_unpackhi_epi8(bytes, zero)};
        __m128i lit[2];
        for (int half = 0; half < 2; half++) {
            __m128i whole[2];
            for (int quarter = 0; quarter < 2; quarter++) {
                const __m128i ints = quarter ? _mm_unpackhi_epi16(words[half], zero) : _mm_unpacklo_epi16(words[half], zero);
                const __m128 product = _mm_mul_ps(_mm_cvtepi32_ps(ints), _mm_loadu_ps(g + k + 8 * half + 4 * quarter));
                whole[quarter] = _mm_cvttps_epi32(_mm_sub_ps(_mm_add_ps(product, shift), shift));
            }
            lit[half] = _mm_max_epi16(_mm_min_epi16(_mm_packs_epi32(whole[0], whole[1]), top), zero);
            if (n)
                lit[half] = _mm_adds_epi16(lit[half], _mm_loadu_si128((const __m128i *)(n + k + 8 * half)));
        }
        _mm_storeu_si128((__m128i *)(o + k), _mm_packus_epi16(lit[0], lit[1]));
    }
#endif
    if (n) {
        for (; k < count; k++)
            o[k] = (uint8_t)clamp_u8(clamp_u8((int)round_to_even((float)l[k] * g[k])) + n[k]);
    } else {
        for (; k < count; k++)
            o[k] = (uint8_t)clamp_u8((int)round_to_even((float)l[k] * g[k]));
    }
}

void expose(const uint8_t *low, ptrdiff_t low_row, const float *gain, ptrdiff_t gain_row,
            const int16_t *noise, ptrdiff_t noise_row, uint8_t *out, ptrdiff_t out_row,
            int width, int height)
{
    for (int v = 0; v < height; v++)
        expose_row(low + v * low_row, gain + v * gain_row, noise ? noise + v * noise_row : NULL,
                   out + v * out_row, 3 * width);
}

/* Python's divmod(n, d) for d > 0: the quotient rounded down, the remainder in [0, d). */
static inline long long floor_divide(long long n, long long d, long long *remainder)
{
    long long q = n / d, r = n % d;
    if (r < 0) {
        q -= 1;
        r += d;
    }
    *remainder = r;
    return q;
}

/* One pixel of Renderer._blend_disc: p + a * (colour - p) + 0.5 in float, truncated. */
static inline void blend_pixel(uint8_t *p, float a, const float colour[3])
{
    for (int c = 0; c < 3; c++) {
        float value = (float)p[c];
        value += a * (colour[c] - value);
        p[c] = (uint8_t)(value + 0.5f);
    }
}

/* disc_coverage at a pixel whose squared distance from the centre is q (float32, as numpy
 * sums it): clip(edge - sqrt(q), 0, 1). */
static inline float coverage_at(float q, float edge)
{
    const float a = edge - sqrtf(q);
    return a < 0.0f ? 0.0f : a > 1.0f ? 1.0f : a;
}

/* Far beyond a squared-distance bound from its threshold (in px^2) the coverage is 0 or 1
 * for certain, however sqrtf rounds (its error is below 1e-5 px at these distances). */
#define COVERAGE_SURE_PX 1e-3

/* A disc's pixel at p, q its squared distance from the centre (px²): blended by its
 * coverage if it lies on the edge (nothing beyond outside), or 1 if it lies fully
 * inside, left for the caller to fill. */
static inline int blend_edge_pixel(uint8_t *p, float q, double outside, double inside, float edge,
                                   const float colour[3])
{
    if ((double)q > outside)
        return 0;
    const float a = (double)q < inside ? 1.0f : coverage_at(q, edge);
    if (a >= 1.0f)
        return 1;
    if (a > 0.0f)
        blend_pixel(p, a, colour);
    return 0;
}

/* render.py Renderer._blend_disc of one DISC_FIELDS disc onto a width x height canvas whose
 * pixel (0, 0) is output pixel (origin_u, origin_v); field_u, field_v the output pixel under
 * the field origin. The coverage is disc_coverage's, worked out per pixel with the same float32
 * operations on the same values; along a row it only grows towards the centre and shrinks
 * after it, so each row is: pixels left of the disc (coverage 0, left as they are), its left
 * edge (blended), its inside (coverage 1: the colour), its right edge, the pixels right of it. */
static void blend_disc(uint8_t *canvas, int width, int height, ptrdiff_t row_bytes, int origin_u, int origin_v,
                       double field_u, double field_v, double mm_per_px, const double *disc)
{
    const double u = (field_u + disc[0] / mm_per_px) - origin_u;    /* to_pixel, then the canvas's origin */
    const double v = (field_v - disc[1] / mm_per_px) - origin_v;
    const double radius_px = disc[2] / mm_per_px;
    long long fu, fv;   /* the centre snapped to 1/DISC_SUBPIXEL_STEPS px: whole pixels and steps */
    const long long iu = floor_divide(llrint(u * DISC_SUBPIXEL_STEPS), DISC_SUBPIXEL_STEPS, &fu);
    const long long iv = floor_divide(llrint(v * DISC_SUBPIXEL_STEPS), DISC_SUBPIXEL_STEPS, &fv);
    const int reach = (int)ceil(radius_px) + 1;
    const long long u0 = iu - reach, v0 = iv - reach, size = 2 * reach + 1;
    const float step_u = (float)((double)fu / DISC_SUBPIXEL_STEPS), step_v = (float)((double)fv / DISC_SUBPIXEL_STEPS);
    const float edge = (float)(radius_px + 0.5);
    const float colour[3] = {(float)disc[3], (float)disc[4], (float)disc[5]};
    const long long a0 = u0 < 0 ? 0 : u0, a1 = u0 + size > width ? width : u0 + size;
    const long long b0 = v0 < 0 ? 0 : v0, b1 = v0 + size > height ? height : v0 + size;
    if (a0 >= a1 || b0 >= b1)
        return;
    const int n = (int)(a1 - a0);
    /* Squared distances beyond `outside` have coverage 0, below `inside` 1. */
    const double outside = ((double)edge + COVERAGE_SURE_PX) * ((double)edge + COVERAGE_SURE_PX);
    const double inside_px = (double)edge - 1.0 - COVERAGE_SURE_PX;
    const double inside = inside_px > 0.0 ? inside_px * inside_px : -1.0;
    /* p + 1 * (colour - p) + 0.5 truncated is the colour itself if it is a whole number */
    int whole = 1;
    for (int c = 0; c < 3; c++)
        whole &= colour[c] >= 0.0f && colour[c] <= 255.0f && colour[c] == floorf(colour[c]);
    float du2[n];
    uint8_t fill[3 * n];
    for (int k = 0; k < n; k++) {
        const float du = (float)(a0 + k - u0 - reach) - step_u;
        du2[k] = du * du;
        for (int c = 0; c < 3; c++)
            fill[3 * k + c] = (uint8_t)colour[c];
    }
    for (long long v_px = b0; v_px < b1; v_px++) {
        const float dv = (float)(v_px - v0 - reach) - step_v;
        const float dv2 = dv * dv;
        uint8_t *row = canvas + v_px * row_bytes + 3 * a0;
        int left = 0, right = n - 1;
        while (left < n && !blend_edge_pixel(row + 3 * left, du2[left] + dv2, outside, inside, edge, colour))
            left++;                         /* up to the first pixel fully inside */
        if (left == n)
            continue;
        while (right > left && !blend_edge_pixel(row + 3 * right, du2[right] + dv2, outside, inside, edge, colour))
            right--;                        /* back from the right, to the last pixel fully inside */
        if (whole) {
            memcpy(row + 3 * left, fill, 3 * (size_t)(right - left + 1));
        } else {
            for (int k = left; k <= right; k++)
                blend_pixel(row + 3 * k, 1.0f, colour);
        }
    }
}

void blend_discs(uint8_t *canvas, int width, int height, ptrdiff_t canvas_row_bytes, int origin_u, int origin_v,
                 double field_u, double field_v, double mm_per_px, const double *discs, int n_discs)
{
    for (int i = 0; i < n_discs; i++)
        blend_disc(canvas, width, height, canvas_row_bytes, origin_u, origin_v, field_u, field_v, mm_per_px,
                   discs + DISC_FIELDS * i);
}

void discs_exposed(const uint8_t *low, ptrdiff_t low_row, int width, int height, int origin_u, int origin_v,
                   double field_u, double field_v, double mm_per_px, const double *discs, int n_discs,
                   const float *gain, ptrdiff_t gain_row, const int16_t *noise, ptrdiff_t noise_row,
                   uint8_t *out, ptrdiff_t out_row)
{
    for (int v = 0; v < height; v++)
        memcpy(out + v * out_row, low + v * low_row, 3 * (size_t)width);
    blend_discs(out, width, height, out_row, origin_u, origin_v, field_u, field_v, mm_per_px, discs, n_discs);
    uint8_t unlit[3 * width];
    for (int v = 0; v < height; v++) {
        memcpy(unlit, out + v * out_row, 3 * (size_t)width);
        expose_row(unlit, gain + v * gain_row, noise ? noise + v * noise_row : NULL, out + v * out_row, 3 * width);
    }
}

/* The covered subpixels among the 2x2 at (row, col) of a mask. */
static inline int covered_2x2(const uint8_t *mask, ptrdiff_t row_bytes, int col)
{
    return (mask[col] != 0) + (mask[col + 1] != 0) + (mask[row_bytes + col] != 0) + (mask[row_bytes + col + 1] != 0);
}

/* One pixel of paint_supersampled: its 4x4 subpixels at column 4u of the mask rows from top. */
static inline void paint_pixel(uint8_t *p, const uint8_t *top, ptrdiff_t mask_row_bytes, int u, const int colour[3])
{
    uint32_t rows[4];
    for (int i = 0; i < 4; i++)
        memcpy(&rows[i], top + i * mask_row_bytes + 4 * u, sizeof rows[i]);
    if ((rows[0] | rows[1] | rows[2] | rows[3]) == 0)
        return;  /* every subpixel keeps the pixel's value, and so do its averages */
    if ((rows[0] & rows[1] & rows[2] & rows[3]) == 0xFFFFFFFFu) {
        for (int c = 0; c < 3; c++)
            p[c] = (uint8_t)colour[c];
        return;
    }
    /* First halving: each 2x2 quad holds n subpixels of the colour and 4 - n of the pixel. */
    const uint8_t *bottom = top + 2 * mask_row_bytes;
    const int n[4] = {covered_2x2(top, mask_row_bytes, 4 * u), covered_2x2(top, mask_row_bytes, 4 * u + 2),
                      covered_2x2(bottom, mask_row_bytes, 4 * u), covered_2x2(bottom, mask_row_bytes, 4 * u + 2)};
    for (int c = 0; c < 3; c++) {
        int sum = 2;
        for (int k = 0; k < 4; k++)
            sum += (n[k] * colour[c] + (4 - n[k]) * p[c] + 2) >> 2;
        p[c] = (uint8_t)(sum >> 2);   /* the second halving */
    }
}

int paint_supersampled(uint8_t *canvas, int width, int height, ptrdiff_t canvas_row_bytes,
                       const uint8_t *mask, ptrdiff_t mask_row_bytes, int supersample,
                       int blue, int green, int red)
{
    const int colour[3] = {blue, green, red};
    if (supersample != 4)
        return -1;
    for (int v = 0; v < height; v++) {
        const uint8_t *top = mask + 4 * (ptrdiff_t)v * mask_row_bytes;      /* the pixel row's 4 subpixel rows */
        uint8_t *p = canvas + v * canvas_row_bytes;
        int u = 0;
        for (; u + 2 <= width; u += 2, p += 6) {   /* two pixels at a time where both are outside or inside */
            uint64_t rows[4];
            for (int i = 0; i < 4; i++)
                memcpy(&rows[i], top + i * mask_row_bytes + 4 * u, sizeof rows[i]);
            if ((rows[0] | rows[1] | rows[2] | rows[3]) == 0)
                continue;
            if ((rows[0] & rows[1] & rows[2] & rows[3]) == UINT64_MAX) {
                for (int c = 0; c < 3; c++)
                    p[c] = p[3 + c] = (uint8_t)colour[c];
                continue;
            }
            paint_pixel(p, top, mask_row_bytes, u, colour);
            paint_pixel(p + 3, top, mask_row_bytes, u + 1, colour);
        }
        if (u < width)
            paint_pixel(p, top, mask_row_bytes, u, colour);
    }
    return 0;
}
