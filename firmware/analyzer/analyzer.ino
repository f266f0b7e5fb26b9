// khr3hv two-channel pressure-sensor analyzer (Arduino Uno).
//
// Reads two FlexiForce divider outputs on A0 (left foot) and A1 (right foot)
// at a fixed rate and prints CSV over serial. Output format (fixed by
// tests/fixtures/analyzer_stream.csv, read by `khr3hv record`/`analyze`):
//
//   # khr3hv-analyzer 1 rate_hz=100 adc_bits=10 adc_ref_v=5.0 supply_v=5.0 rm_ohm=100000
//   t_us,adc_l,adc_r
//   1234,93,412
//
// The banner and header are printed at start-up and again after each rate
// change. Send "R<hz>\n" (1..500) to change the rate at run time.
// Circuit: firmware/README.md.

#ifndef SAMPLE_HZ
#define SAMPLE_HZ 100  // 10 ms: the simulation's ADC period
#endif
#ifndef BAUD
#define BAUD 115200
#endif
#define MAX_HZ 500     // ~20 bytes a line: 115200 baud carries ~570 lines/s
#define RM_OHM 100000  // divider resistor, as the plugin's default rm
#define SUPPLY_V "5.0"

const uint8_t PIN_L = A0;
const uint8_t PIN_R = A1;

unsigned long period_us = 1000000UL / SAMPLE_HZ;
unsigned long next_us = 0;
char cmd[8];
uint8_t ncmd = 0;

void printHeader() {
  Serial.print(F("# khr3hv-analyzer 1 rate_hz="));
  Serial.print(1000000UL / period_us);
  Serial.print(F(" adc_bits=10 adc_ref_v=5.0 supply_v=" SUPPLY_V " rm_ohm="));
  Serial.println(RM_OHM);
  Serial.println(F("t_us,adc_l,adc_r"));
}

void readCommand() {
  while (Serial.available() > 0) {
    char c = Serial.read();
    if (c == '\n' || c == '\r') {
      cmd[ncmd] = '\0';
      if (ncmd > 1 && cmd[0] == 'R') {
        long hz = atol(cmd + 1);
        if (hz >= 1 && hz <= MAX_HZ) {
          period_us = 1000000UL / (unsigned long)hz;
          printHeader();
          next_us = micros();
        } else {
          Serial.println(F("# error: rate must be 1..500 Hz"));
        }
      }
      ncmd = 0;
    } else if (ncmd < sizeof(cmd) - 1) {
      cmd[ncmd++] = c;
    }
  }
}

void setup() {
  Serial.begin(BAUD);
  analogReference(DEFAULT);  // AVcc = 5 V: the divider's supply, ratiometric
  printHeader();
  next_us = micros();
}

void loop() {
  readCommand();
  // signed difference: correct across the micros() wrap (~71 min)
  if ((long)(micros() - next_us) < 0) return;
  unsigned long t = micros();
  int l = analogRead(PIN_L);
  int r = analogRead(PIN_R);
  next_us += period_us;
  // fell more than a period behind (serial blocked): resynchronise, a gap
  // in t_us shows it
  if ((long)(micros() - next_us) > (long)period_us) next_us = micros();
  Serial.print(t);
  Serial.print(',');
  Serial.print(l);
  Serial.print(',');
  Serial.println(r);
}
