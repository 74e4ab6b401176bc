/*
 * wncs_auth.h -- Chaskey-12 and the link's 32-bit tags (the C of wncs.firmware.linkauth).
 *
 * Chaskey (Mouha et al., SAC 2014; Chaskey-12: ePrint 2015/1182, ISO/IEC 29192-6) is a MAC of 128-bit
 * key, state and block made of 32-bit additions, rotations and xors. wncs_chaskey() is the whole
 * algorithm, any message length (the published test vectors check it, tests/firmware/test_linkauth.py);
 * the link authenticates each frame with one block shorter than 16 bytes, so a node keeps only K ^ K2
 * and the first word of K2 (wncs_auth_key_t, generated into include/wncs_key.h) and a frame's tag is
 *
 *     tag = word 0 of pi(K ^ K2 ^ pad(m)) ^ K2[0],    pad(m) = m | 0x01 | 0...
 *
 * (wncs_auth_tag). The permutation pi has WNCS_CHASKEY_ROUNDS rounds (12; the tests build 8 to meet
 * the vectors of the original Chaskey too); an architecture may have its own (wncs_arch.h,
 * WNCS_ARCH_AUTH_H: the AVR's in assembler, checked in simavr against this C).
 */
#ifndef WNCS_AUTH_H
#define WNCS_AUTH_H

#include <stdint.h>
#include "wncs_arch.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef WNCS_CHASKEY_ROUNDS
#  define WNCS_CHASKEY_ROUNDS 12
#endif

/* What a node keeps of the pair's key (wncs.firmware.linkauth.firmware_key). */
typedef struct {
    uint32_t kk2[4]; /* K ^ K2 */
    uint32_t k2_0;   /* K2[0] */
} wncs_auth_key_t;

#if defined(WNCS_ARCH_AUTH_H)
#  include WNCS_ARCH_AUTH_H
#endif

/* The permutation pi, WNCS_CHASKEY_ROUNDS rounds, in place. */
void wncs_chaskey_permute(uint32_t v[4]);
/* K1 = 2 K, K2 = 4 K in GF(2^128) (the key schedule). */
void wncs_chaskey_subkeys(const uint32_t k[4], uint32_t k1[4], uint32_t k2[4]);
/* The 128-bit tag of the len bytes at m. */
void wncs_chaskey(const uint32_t k[4], const uint32_t k1[4], const uint32_t k2[4], const uint8_t *m, uint16_t len,
                  uint32_t tag[4]);
/* The link's tag of a message of len < 16 bytes. */
uint32_t wncs_auth_tag(const wncs_auth_key_t *key, const uint8_t *m, uint8_t len);
/* 1 if the 4 bytes at t (little endian) are `tag`, examined in full whatever differs (no early exit). */
uint8_t wncs_auth_tag_equal(const uint8_t *t, uint32_t tag);

#ifdef __cplusplus
}
#endif

#endif /* WNCS_AUTH_H */
