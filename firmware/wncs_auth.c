/* wncs_auth.c -- see wncs_auth.h. */
#include "wncs_auth.h"

#if (WNCS_CHASKEY_ROUNDS % 4) != 0
#  error "WNCS_CHASKEY_ROUNDS must be a multiple of 4 (8: Chaskey, 12: Chaskey-12)"
#endif

#define AUTH_ROTL(x, b) ((uint32_t)(((x) << (b)) | ((x) >> (32 - (b)))))

#if !defined(WNCS_ARCH_HAS_CHASKEY_PERMUTE)
void wncs_chaskey_permute(uint32_t v[4])
{
    uint32_t v0 = v[0], v1 = v[1], v2 = v[2], v3 = v[3];
    uint8_t r;
    for (r = 0u; r < (uint8_t)WNCS_CHASKEY_ROUNDS; r++) {
        v0 += v1;
        v1 = AUTH_ROTL(v1, 5);
        v1 ^= v0;
        v0 = AUTH_ROTL(v0, 16);
        v2 += v3;
        v3 = AUTH_ROTL(v3, 8);
        v3 ^= v2;
        v0 += v3;
        v3 = AUTH_ROTL(v3, 13);
        v3 ^= v0;
        v2 += v1;
        v1 = AUTH_ROTL(v1, 7);
        v1 ^= v2;
        v2 = AUTH_ROTL(v2, 16);
    }
    v[0] = v0;
    v[1] = v1;
    v[2] = v2;
    v[3] = v3;
}
#endif

static void auth_times_two(uint32_t out[4], const uint32_t in[4])
{
    out[0] = (in[0] << 1) ^ ((in[3] >> 31) != 0u ? 0x87u : 0u);
    out[1] = (in[1] << 1) | (in[0] >> 31);
    out[2] = (in[2] << 1) | (in[1] >> 31);
    out[3] = (in[3] << 1) | (in[2] >> 31);
}

void wncs_chaskey_subkeys(const uint32_t k[4], uint32_t k1[4], uint32_t k2[4])
{
    auth_times_two(k1, k);
    auth_times_two(k2, k1);
}

static uint32_t auth_le32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

void wncs_chaskey(const uint32_t k[4], const uint32_t k1[4], const uint32_t k2[4], const uint8_t *m, uint16_t len,
                  uint32_t tag[4])
{
    uint32_t v[4];
    uint8_t last[16];
    const uint32_t *l;
    uint16_t left = len;
    uint8_t i;
    for (i = 0u; i < 4u; i++) {
        v[i] = k[i];
    }
    while (left > 16u) { /* every block but the last */
        for (i = 0u; i < 4u; i++) {
            v[i] ^= auth_le32(m + 4u * i);
        }
        wncs_chaskey_permute(v);
        m += 16;
        left = (uint16_t)(left - 16u);
    }
    if (len != 0u && left == 16u) { /* a whole last block: K1 */
        for (i = 0u; i < 16u; i++) {
            last[i] = m[i];
        }
        l = k1;
    } else { /* padded: the bytes, 0x01, zeros; K2 */
        for (i = 0u; i < 16u; i++) {
            last[i] = i < left ? m[i] : (i == left ? 0x01u : 0u);
        }
        l = k2;
    }
    for (i = 0u; i < 4u; i++) {
        v[i] ^= auth_le32(&last[4u * i]) ^ l[i];
    }
    wncs_chaskey_permute(v);
    for (i = 0u; i < 4u; i++) {
        tag[i] = v[i] ^ l[i];
    }
}

uint32_t wncs_auth_tag(const wncs_auth_key_t *key, const uint8_t *m, uint8_t len)
{
    uint8_t blk[16];
    uint32_t v[4];
    uint8_t i;
    for (i = 0u; i < 16u; i++) {
        blk[i] = i < len ? m[i] : (i == len ? 0x01u : 0u);
    }
    for (i = 0u; i < 4u; i++) {
        v[i] = key->kk2[i] ^ auth_le32(&blk[4u * i]);
    }
    wncs_chaskey_permute(v);
    return v[0] ^ key->k2_0;
}

uint8_t wncs_auth_tag_equal(const uint8_t *t, uint32_t tag)
{
    uint8_t d = (uint8_t)(t[0] ^ (uint8_t)tag);
    d |= (uint8_t)(t[1] ^ (uint8_t)(tag >> 8));
    d |= (uint8_t)(t[2] ^ (uint8_t)(tag >> 16));
    d |= (uint8_t)(t[3] ^ (uint8_t)(tag >> 24));
    return (uint8_t)(d == 0u);
}
