# A checkpoint's weights over DDS (an actor on another host has no share of the trainer's
# disk), in chunks: the .safetensors bytes and the metadata (the .json sidecar's text). An
# actor loads them only when every chunk of one content came and the content's hash matches
# (and, where the actor has a shared weights key, the hash's HMAC-SHA256 under it).
std_msgs/Header header
uint64 step          # the learner's step of these weights
string sha256        # hex SHA-256 of the whole content: the .safetensors bytes, then the metadata's UTF-8 bytes
string hmac_sha256   # hex HMAC-SHA256 of sha256's 64 characters under the trainer's weights key (checked on each chunk); empty: unsigned
uint32 chunk         # this chunk's index, from 0
uint32 chunks        # the content's number of chunks
string meta_json     # the metadata (a JSON object): in every chunk, the same
uint8[] data         # this chunk's part of the .safetensors bytes
