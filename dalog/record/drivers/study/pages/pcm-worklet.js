// The microphone's samples, as they come (128 a block), to the page; the page cuts them into
// 100 ms blocks of 16-bit PCM for the server.
class PcmTap extends AudioWorkletProcessor {
  process(inputs) {
    const input = inputs[0];
    if (input && input[0]) this.port.postMessage(input[0].slice(0));
    return true;
  }
}
registerProcessor("pcm-tap", PcmTap);
