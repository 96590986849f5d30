/* AVIS-II sensor board: Arduino Nano streaming IR distances, inductive sensors and IMU roll to the Pi.
 *
 * Wire protocol v1 (hal/sensorboard/codec.py is the reference; frame.c encodes it): 26-byte frames at
 * FRAME_PERIOD_MS over USB serial at 115200 8N1. The Nano never acts on the magnets: it only reports.
 *
 * Pin map (reference build; adapt to the harness, keep the frame order IR0..IR6, IND0, IND1):
 *   IR0..IR4 (front obstacle module) A0..A4, IR5, IR6 (hind) A6, A7 - Sharp GP2Y0A41SK0F analogue;
 *   IND0 (front foot) D2, IND1 (hind foot) D3 - inductive proximity, active LOW (NPN open collector);
 *   IMU on I2C (A4/A5 are I2C on a Nano: if the IMU is used, move IR4 to a free analogue pin).
 * The IMU read is a stub here (roll = 0, STATUS_IMU_FAULT set) until the chosen IMU's driver is added.
 *
 * Rules: fixed-rate loop on millis() deadlines; a late loop sets STATUS_OVERRUN; the first frame after
 * reset carries STATUS_RESET so the host does not count a sequence gap.
 */
#include <Arduino.h>

extern "C" {
#include "frame.h"
}

static const uint16_t FRAME_PERIOD_MS = 10;  /* 100 Hz */
static const uint8_t IR_PINS[AVIS_N_IR] = {A0, A1, A2, A3, A4, A6, A7};
static const uint8_t IND_PINS[2] = {2, 3};
static const uint16_t IR_MAX_MM = 300;       /* beyond this the sensor reports "nothing within range" */

static uint16_t ir_to_mm(int adc) {
    /* GP2Y0A41SK0F: distance ~ 12.08 / volts - 0.42 cm (datasheet fit, 4..30 cm). */
    if (adc < 40) return 0;
    float volts = adc * (5.0f / 1023.0f);
    float mm = (12.08f / volts - 0.42f) * 10.0f;
    if (mm < 40.0f || mm > IR_MAX_MM) return 0;
    return (uint16_t)mm;
}

static avis_frame_t frame;
static uint32_t next_ms;
static uint8_t status_bits = AVIS_STATUS_RESET;

void setup() {
    Serial.begin(115200);
    for (uint8_t i = 0; i < 2; i++) pinMode(IND_PINS[i], INPUT_PULLUP);
    next_ms = millis();
}

void loop() {
    uint32_t now = millis();
    if ((int32_t)(now - next_ms) < 0) return;
    if ((int32_t)(now - next_ms) > FRAME_PERIOD_MS) {
        status_bits |= AVIS_STATUS_OVERRUN;
        next_ms = now;  /* skip missed slots, do not burst */
    }
    next_ms += FRAME_PERIOD_MS;

    for (uint8_t i = 0; i < AVIS_N_IR; i++) frame.ir_mm[i] = ir_to_mm(analogRead(IR_PINS[i]));
    frame.steel = (digitalRead(IND_PINS[0]) == LOW ? 0x01 : 0) | (digitalRead(IND_PINS[1]) == LOW ? 0x02 : 0);
    frame.roll_mrad = 0;                      /* IMU stub */
    frame.status = status_bits | AVIS_STATUS_IMU_FAULT;

    uint8_t out[AVIS_FRAME_LEN];
    avis_encode_frame(&frame, out);
    Serial.write(out, AVIS_FRAME_LEN);
    frame.seq++;
    status_bits = 0;
}
