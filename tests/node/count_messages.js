// What Foxglove's own reader sees: for each MCAP file given, the number of messages that
// @mcap/core's indexed reader (McapIndexedReader: the summary, chunk indexes and message
// indexes, nothing read linearly) yields. Prints one JSON object {file: count}.
// Usage: node count_messages.js FILE...  (exit 1, with the error, if a file cannot be read)
"use strict";

const fs = require("fs/promises");
const { McapIndexedReader } = require("@mcap/core");
const fzstd = require("fzstd");

class FileReadable {
  constructor(handle) {
    this.handle = handle;
  }
  async size() {
    return BigInt((await this.handle.stat()).size);
  }
  async read(offset, length) {
    const buffer = Buffer.alloc(Number(length));
    await this.handle.read(buffer, 0, Number(length), Number(offset));
    return new Uint8Array(buffer.buffer, buffer.byteOffset, buffer.length);
  }
}

const decompressHandlers = {
  zstd: (buffer, size) => fzstd.decompress(buffer, new Uint8Array(Number(size))),
};

async function count(file) {
  const handle = await fs.open(file, "r");
  try {
    const reader = await McapIndexedReader.Initialize({
      readable: new FileReadable(handle),
      decompressHandlers,
    });
    let n = 0;
    for await (const message of reader.readMessages()) {
      if (!reader.channelsById.has(message.channelId)) {
        throw new Error(`message on unknown channel ${message.channelId}`);
      }
      n += 1;
    }
    return n;
  } finally {
    await handle.close();
  }
}

async function main() {
  const counts = {};
  for (const file of process.argv.slice(2)) {
    counts[file] = await count(file);
  }
  process.stdout.write(JSON.stringify(counts) + "\n");
}

main().catch((error) => {
  process.stderr.write(`${error.stack || error}\n`);
  process.exit(1);
});
