/* AVIS-II sensor-board frame encoder (wire protocol v1), plain C99 for the Nano and for the host test.
 *
 * Frame, 26 bytes, little-endian (see hal/sensorboard/codec.py, the reference):
 *   A5 5A | len=21 | version=1 | seq u16 | ir_mm[7] u16 | steel u8 (bit0 IND0 front, bit1 IND1 hind)
 *   | roll int16 mrad | status u8 | crc u16 = CRC-16/CCITT-FALSE over len..status
 * Rules: no allocation, no globals, no floating point; the caller owns every buffer.
 */
#ifndef AVIS_FRAME_H
#define AVIS_FRAME_H

#include <stdint.h>

#define AVIS_FRAME_LEN 26
#define AVIS_PAYLOAD_LEN 21
#define AVIS_FRAME_VERSION 1
#define AVIS_N_IR 7

#define AVIS_STATUS_IMU_FAULT 0x01
#define AVIS_STATUS_IR_FAULT 0x02
#define AVIS_STATUS_OVERRUN 0x04
#define AVIS_STATUS_RESET 0x08

typedef struct {
    uint16_t seq;
    uint16_t ir_mm[AVIS_N_IR]; /* 0 = nothing within range */
    uint8_t steel;             /* bit0 IND0 (front), bit1 IND1 (hind) */
    int16_t roll_mrad;
    uint8_t status;
} avis_frame_t;

uint16_t avis_crc16_ccitt(const uint8_t *data, uint16_t len);

/* Writes exactly AVIS_FRAME_LEN bytes to out; returns AVIS_FRAME_LEN. */
uint8_t avis_encode_frame(const avis_frame_t *frame, uint8_t out[AVIS_FRAME_LEN]);

#endif
