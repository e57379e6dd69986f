// RoboSapien IR bridge: one sketch for AVR (Uno, Nano), ESP32, ESP8266 and RP2040 boards, on the Arduino-IRremote
// library (4.x: Library Manager, "IRremote" by shirriff, z3t0, ArminJo). Not built for a board or flashed by this
// project's tests: its line reader, request handler and frame transmitter (both drive modes) are compiled for the
// test machine, the frames checked against tasks/hardware/ir.py, and the emulator (tasks/hardware/emulator.py), which
// is what CI runs, is checked to answer every line as they do.
//
// Line protocol (115200 baud 8N1 on USB serial, or TCP port 7777 with WIFI_BRIDGE on an ESP32/ESP8266; ASCII, one
// request -> one reply, lines end with '\n', every '\r' is dropped, an empty line gets no reply, requests are
// case-sensitive and spaced exactly as below; lines from the bridge that start with '#' are log lines the host skips):
//   PING        -> PONG robosapien-ir-bridge 2   (2: the protocol's version, BRIDGE_IDENTITY below)
//   SEND <hh>   -> OK <hh>             after the frame has been transmitted (hh: two hex digits, 80..FF)
//               -> ERR <hh> bad-code   outside 80..FF
//               -> ERR ? syntax <...>  the argument is not two hex digits, so there is no code to echo
//   other       -> ERR unknown-request <the whole line>     ERR too-long      line over 32 characters
// Both SEND replies echo the code (in upper case), so the host tells a late reply to an earlier, interrupted SEND from
// the reply to its current one. Protocol 1 refused a SEND with a bare "ERR <reason>"; the host still drives such a
// bridge, with a warning to re-flash this sketch.
// Host side: serial:///dev/ttyUSB0, serial://COM3, or socket://<board's address>:7777.
//
// Failsafe: a walk or turn goes on until the robot's next command. The host sends STOP after each 3.2 s hold, on every
// error and signal, but a host that dies, sleeps or loses the link mid-hold cannot; so the bridge itself sends STOP
// when a walk or turn (the codes of WALK_CODES) has been followed by no request for FAILSAFE_MS, longer than any
// hold, or when the TCP host that sent it disconnects. It logs "# failsafe: STOP sent".
//
// Frame (tasks/hardware/ir.py is the reference): unit = 1/1200 s = 833 us; header 8 units on; then 8 bits MSB first,
// each a gap (off) of 1 unit (0) or 4 units (1) followed by 1 unit on. "On" is the carrier: IRremote takes whole kHz,
// so 39 kHz (0.5 % below the remote's 39.2 kHz, well inside a receiver module's band).
//
// Two ways to reach the robot (choose with DRIVE_RECEIVER_LINE):
//   0: an IR LED (940 nm) on IR_SEND_PIN through a transistor and ~47 ohm, modulated by IRremote;
//   1: a wire to the robot's own IR receiver output (demodulated, idle high, low while IR is seen), through 1 kohm:
//      the bridge pulls the line low for "on" and lets it float (input) for "off", so it never fights the receiver.
//      No carrier, no line of sight; share the grounds. The robot's receiver runs at 3.3-5 V: with a 3.3 V board
//      (ESP32, RP2040) the open-drain drive never raises the line, so it is safe.

#define DRIVE_RECEIVER_LINE 0
#define WIFI_BRIDGE 0            // 1: ESP32/ESP8266 join WIFI_SSID and serve the protocol on TCP port BRIDGE_PORT
#define WIFI_SSID "your-network"
#define WIFI_PASSWORD "your-password"
#define BRIDGE_PORT 7777

#if defined(ARDUINO_ARCH_AVR)
#define IR_SEND_PIN 3            // IRremote's default on an Uno/Nano (Timer2, OC2B)
#define LINE_PIN 4
#elif defined(ARDUINO_ARCH_ESP32)
#define IR_SEND_PIN 4
#define LINE_PIN 5
#elif defined(ARDUINO_ARCH_ESP8266)
#define IR_SEND_PIN 14           // D5
#define LINE_PIN 12              // D6
#elif defined(ARDUINO_ARCH_RP2040)
#define IR_SEND_PIN 15
#define LINE_PIN 14
#else
#define IR_SEND_PIN 3
#define LINE_PIN 4
#endif

#define BAUD 115200
// The protocol's identity and the echo of a SEND refusal that names no code. The host declares the same facts
// (tasks/hardware/transmitters.py: BRIDGE_NAME, PROTOCOL_VERSION, NO_CODE) and a test checks the two agree; a change
// to the replies bumps the version in both.
#define BRIDGE_IDENTITY "robosapien-ir-bridge 2"
#define NO_CODE "?"
#define UNIT_US 833
#define CARRIER_KHZ 39
#define MAX_LINE 32
// The four primitives the host holds (turn_right, walk_forward, walk_backward, turn_left: tasks/hardware/ir.py), each
// of which the robot carries on until told otherwise, and STOP; a test checks them against the host's table.
#define WALK_CODES {0x80, 0x86, 0x87, 0x88}
#define STOP_CODE 0x8E
#define FAILSAFE_MS 5000UL  // the host's hold is 3.2 s, and a lossy link's repeats come more often

#if !DRIVE_RECEIVER_LINE
#include <IRremote.hpp>
#endif

#if WIFI_BRIDGE
#if defined(ARDUINO_ARCH_ESP32)
#include <WiFi.h>
#elif defined(ARDUINO_ARCH_ESP8266)
#include <ESP8266WiFi.h>
#else
#error "WIFI_BRIDGE needs an ESP32 or ESP8266 board"
#endif
static WiFiServer server(BRIDGE_PORT);
static WiFiClient client;
static bool hadClient = false;  // a TCP host was connected: its going is seen once, so its walk is stopped once
#endif

// One line buffer per input stream: USB serial and (with WIFI_BRIDGE) the TCP client.
struct LineReader {
  char line[MAX_LINE + 1];
  uint8_t len = 0;
  bool overflow = false;
};
static LineReader serialReader;
#if WIFI_BRIDGE
static LineReader tcpReader;
#endif

static uint16_t frame[17];

static void buildFrame(uint8_t code) {
  frame[0] = 8 * UNIT_US;
  for (int8_t bit = 7, i = 1; bit >= 0; --bit, i += 2) {
    frame[i] = ((code >> bit) & 1) ? 4 * UNIT_US : UNIT_US;  // space
    frame[i + 1] = UNIT_US;                                  // mark
  }
}

static void sendFrame(uint8_t code) {
  buildFrame(code);
#if DRIVE_RECEIVER_LINE
  noInterrupts();  // the 833 us grid tolerates +-20 %, but an interrupt mid-bit could stretch a mark
  for (uint8_t i = 0; i < 17; ++i) {
    if (i % 2 == 0) {
      pinMode(LINE_PIN, OUTPUT);
      digitalWrite(LINE_PIN, LOW);  // "IR seen"
    } else {
      pinMode(LINE_PIN, INPUT);  // released: the receiver's pull-up makes it idle-high
    }
    delayMicroseconds(frame[i]);
  }
  pinMode(LINE_PIN, INPUT);
  interrupts();
#else
  IrSender.sendRaw(frame, 17, CARRIER_KHZ);  // marks and spaces in us, mark first
#endif
}

static int hexDigit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// The failsafe's state (the header): whether the robot walks or turns on a code of WALK_CODES, and since when the host
// has been silent.
static const uint8_t walkCodes[] = WALK_CODES;
static bool walking = false;
static unsigned long lastRequestMs = 0;  // millis() at the last request line

static bool isWalk(uint8_t code) {
  for (uint8_t walk : walkCodes) {
    if (code == walk) return true;
  }
  return false;
}

// Starts the refusal of a SEND, "ERR <echo> ", the echo being the code (or NO_CODE); the caller ends the line with its
// reason. Every SEND refusal goes through here, so each names the request it answers.
static void refuseSend(Print &out, const char *echo) {
  out.print(F("ERR "));
  out.print(echo);
  out.print(' ');
}

static void handle(const char *req, Print &out) {
  lastRequestMs = millis();  // any request: the host is alive
  if (strcmp(req, "PING") == 0) {
    out.println(F("PONG " BRIDGE_IDENTITY));
  } else if (strncmp(req, "SEND ", 5) == 0) {
    const char *arg = req + 5;
    int hi = hexDigit(arg[0]), lo = arg[0] ? hexDigit(arg[1]) : -1;
    if (hi < 0 || lo < 0 || arg[2] != '\0') {
      refuseSend(out, NO_CODE);
      out.print(F("syntax SEND needs two hex digits, got "));
      out.println(arg);
      return;
    }
    uint8_t code = (uint8_t)(hi * 16 + lo);
    char hex[3] = {"0123456789ABCDEF"[code >> 4], "0123456789ABCDEF"[code & 15], '\0'};
    if (code < 0x80) {
      refuseSend(out, hex);
      out.println(F("bad-code outside 80..FF"));
      return;
    }
    sendFrame(code);
    walking = isWalk(code);
    out.print(F("OK "));
    out.println(hex);
  } else {
    out.print(F("ERR unknown-request "));
    out.println(req);
  }
}

static void feed(LineReader &r, Stream &in, Print &out) {
  while (in.available() > 0) {
    char c = (char)in.read();
    if (c == '\r') continue;
    if (c == '\n') {
      r.line[r.len] = '\0';
      if (r.overflow) out.println(F("ERR too-long"));
      else if (r.len > 0) handle(r.line, out);
      r.len = 0;
      r.overflow = false;
    } else if (r.len < MAX_LINE) {
      r.line[r.len++] = c;
    } else {
      r.overflow = true;
    }
  }
}

// STOP for a walk or turn the host has gone silent after (the header's failsafe), or at once with `now` true.
static void failsafe(bool now, Print &log) {
  if (walking && (now || millis() - lastRequestMs >= FAILSAFE_MS)) {
    sendFrame(STOP_CODE);
    walking = false;
    log.println(F("# failsafe: STOP sent"));
  }
}

void setup() {
  Serial.begin(BAUD);
#if DRIVE_RECEIVER_LINE
  pinMode(LINE_PIN, INPUT);
#else
  IrSender.begin(IR_SEND_PIN);
#endif
#if WIFI_BRIDGE
  WiFi.mode(WIFI_STA);
  WiFi.begin(WIFI_SSID, WIFI_PASSWORD);
  while (WiFi.status() != WL_CONNECTED) delay(200);
  server.begin();
  server.setNoDelay(true);
  Serial.print(F("# " BRIDGE_IDENTITY " on socket://"));
  Serial.print(WiFi.localIP());
  Serial.print(':');
  Serial.println(BRIDGE_PORT);
#endif
  Serial.println(F("# " BRIDGE_IDENTITY " ready"));
}

void loop() {
  feed(serialReader, Serial, Serial);
#if WIFI_BRIDGE
  if (!client || !client.connected()) {
    if (hadClient) failsafe(true, Serial);  // the TCP host is gone: a walk it sent must not go on
    hadClient = false;
    WiFiClient next = server.available();  // one host at a time, as on a serial port
    if (next) {
      client = next;
      hadClient = true;
      client.setNoDelay(true);
      tcpReader.len = 0;
      tcpReader.overflow = false;
    }
  }
  if (client && client.connected()) feed(tcpReader, client, client);
#endif
  failsafe(false, Serial);
}
