/* Embedding Surge in a C Vulkan application through the C API (crates/surge-capi/include/surge.h).
 *
 * The app creates its own instance and device (with what surge_vulkan_device_requirements lists),
 * hands them to Surge, steps FRAMES frames printing each frame's statistics, then copies Surge's
 * particle positions and ids out of Surge's own VkBuffers with a vkCmdCopyBuffer of its own and
 * checks them against surge_simulation_read_particles. It runs the first frame again on a device
 * Surge creates itself ("own stats" line), and a scene with a box moved from code ("moved stats").
 * Last, it shows that bad input gives an error status and a message, and the process goes on:
 * null pointers, malformed scene TOML, bad UTF-8, a destroyed handle, a device created without a
 * feature Surge needs.
 *
 * Synchronisation (README, "Embedding"): Surge submits on the app's queue; when
 * surge_simulation_step has returned, the frame's writes are done, and a copy the app submits
 * afterwards on the same queue, behind a barrier from compute writes to transfer reads, sees them.
 * The app waits for its copy (a fence) before the next Surge call.
 *
 *   cc -std=c11 examples/c/embed.c -Icrates/surge-capi/include -Ltarget/release -lsurge_capi \
 *      -lvulkan -lm -Wl,-rpath,$PWD/target/release -o embed && ./embed SCENE.toml FRAMES
 *
 * The test tests/c_embed.rs builds and runs it. Output: one "stats {json}" line per frame, then
 * "particles N", "copy: equal" and one "bad: NAME STATUS MESSAGE" line per bad input; exit status
 * 0 when every check held.
 */

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "surge.h"

#define CHECK_VK(call)                                                                   \
    do {                                                                                 \
        VkResult result_ = (call);                                                       \
        if (result_ != VK_SUCCESS) {                                                     \
            fprintf(stderr, "%s:%d: %s failed: %d\n", __FILE__, __LINE__, #call, result_); \
            exit(1);                                                                     \
        }                                                                                \
    } while (0)

#define CHECK_SURGE(call)                                                                \
    do {                                                                                 \
        SurgeStatus status_ = (call);                                                    \
        if (status_ != SURGE_STATUS_OK) {                                                \
            fprintf(stderr, "%s:%d: %s: status %d: %s\n", __FILE__, __LINE__, #call,    \
                    (int)status_, surge_last_error_message());                           \
            exit(1);                                                                     \
        }                                                                                \
    } while (0)

typedef struct App {
    VkInstance instance;
    uint32_t api_version;
    VkPhysicalDevice physical_device;
    uint32_t queue_family;
    VkDevice device;
    VkQueue queue;
    SurgeVulkanInstance surge_instance;
    SurgeVulkanDevice surge_device;
} App;

static void create_instance(App *app) {
    uint32_t loader = VK_API_VERSION_1_0;
    CHECK_VK(vkEnumerateInstanceVersion(&loader));
    app->api_version = loader < VK_API_VERSION_1_3 ? loader : VK_API_VERSION_1_3;
    VkApplicationInfo info = {
        .sType = VK_STRUCTURE_TYPE_APPLICATION_INFO,
        .pApplicationName = "surge c embed",
        .apiVersion = app->api_version,
    };
    VkInstanceCreateInfo create = {
        .sType = VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO,
        .pApplicationInfo = &info,
    };
    CHECK_VK(vkCreateInstance(&create, NULL, &app->instance));
    uint32_t count = 0;
    CHECK_VK(vkEnumeratePhysicalDevices(app->instance, &count, NULL));
    VkPhysicalDevice devices[16];
    if (count > 16) count = 16;
    CHECK_VK(vkEnumeratePhysicalDevices(app->instance, &count, devices));
    for (uint32_t d = 0; d < count; d++) {
        uint32_t families = 0;
        vkGetPhysicalDeviceQueueFamilyProperties(devices[d], &families, NULL);
        VkQueueFamilyProperties props[16];
        if (families > 16) families = 16;
        vkGetPhysicalDeviceQueueFamilyProperties(devices[d], &families, props);
        for (uint32_t f = 0; f < families; f++) {
            if (props[f].queueFlags & VK_QUEUE_COMPUTE_BIT) {
                app->physical_device = devices[d];
                app->queue_family = f;
                app->surge_instance = (SurgeVulkanInstance){
                    .get_instance_proc_addr = vkGetInstanceProcAddr,
                    .instance = app->instance,
                    .api_version = app->api_version,
                    .extensions = NULL,
                    .extension_count = 0,
                    .physical_device = app->physical_device,
                };
                return;
            }
        }
    }
    fprintf(stderr, "no Vulkan physical device with a compute queue\n");
    exit(1);
}

/* A device with Surge's requirements; without robustBufferAccess when `drop_robustness`. */
static void create_device(App *app, int drop_robustness) {
    SurgeDeviceRequirements needs;
    CHECK_SURGE(surge_vulkan_device_requirements(&app->surge_instance, &needs));
    VkPhysicalDeviceFeatures features = needs.features;
    if (drop_robustness) features.robustBufferAccess = VK_FALSE;
    VkPhysicalDeviceTimelineSemaphoreFeatures timeline = {
        .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_TIMELINE_SEMAPHORE_FEATURES,
        .timelineSemaphore = VK_TRUE,
    };
    VkPhysicalDeviceZeroInitializeWorkgroupMemoryFeatures zero = {
        .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ZERO_INITIALIZE_WORKGROUP_MEMORY_FEATURES,
        .shaderZeroInitializeWorkgroupMemory = VK_TRUE,
    };
    VkPhysicalDeviceRobustness2FeaturesEXT robustness2 = {
        .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ROBUSTNESS_2_FEATURES_EXT,
        .robustBufferAccess2 = needs.robust_buffer_access2 ? VK_TRUE : VK_FALSE,
        .robustImageAccess2 = needs.robust_image_access2 ? VK_TRUE : VK_FALSE,
    };
    VkPhysicalDeviceImageRobustnessFeatures image_robustness = {
        .sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_IMAGE_ROBUSTNESS_FEATURES,
        .robustImageAccess = VK_TRUE,
    };
    void *next = NULL;
    if (needs.timeline_semaphore) {
        timeline.pNext = next;
        next = &timeline;
    }
    if (needs.zero_initialize_workgroup_memory) {
        zero.pNext = next;
        next = &zero;
    }
    if (needs.robust_buffer_access2 || needs.robust_image_access2) {
        robustness2.pNext = next;
        next = &robustness2;
    }
    if (needs.robust_image_access) {
        image_robustness.pNext = next;
        next = &image_robustness;
    }
    float priority = 1.0f;
    VkDeviceQueueCreateInfo queue = {
        .sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO,
        .queueFamilyIndex = app->queue_family,
        .queueCount = 1,
        .pQueuePriorities = &priority,
    };
    VkDeviceCreateInfo create = {
        .sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO,
        .pNext = next,
        .queueCreateInfoCount = 1,
        .pQueueCreateInfos = &queue,
        .enabledExtensionCount = needs.extension_count,
        .ppEnabledExtensionNames = needs.extensions,
        .pEnabledFeatures = &features,
    };
    CHECK_VK(vkCreateDevice(app->physical_device, &create, NULL, &app->device));
    vkGetDeviceQueue(app->device, app->queue_family, 0, &app->queue);
    app->surge_device = (SurgeVulkanDevice){
        .device = app->device,
        .extensions = needs.extensions,
        .extension_count = needs.extension_count,
        .features = features,
        .timeline_semaphore = needs.timeline_semaphore,
        .zero_initialize_workgroup_memory = needs.zero_initialize_workgroup_memory,
        .robust_buffer_access2 = needs.robust_buffer_access2,
        .robust_image_access2 = needs.robust_image_access2,
        .robust_image_access = needs.robust_image_access,
        .queue_family_index = app->queue_family,
        .queue_index = 0,
    };
}

/* Copies `count` regions (buffer, offset, size) one after the other into host memory `out`. */
static void copy_to_host(App *app, uint32_t count, const SurgeBuffer *sources, const uint64_t *sizes,
                         void *out) {
    uint64_t total = 0;
    for (uint32_t i = 0; i < count; i++) total += sizes[i];
    VkBufferCreateInfo info = {
        .sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO,
        .size = total,
        .usage = VK_BUFFER_USAGE_TRANSFER_DST_BIT,
        .sharingMode = VK_SHARING_MODE_EXCLUSIVE,
    };
    VkBuffer target;
    CHECK_VK(vkCreateBuffer(app->device, &info, NULL, &target));
    VkMemoryRequirements needs;
    vkGetBufferMemoryRequirements(app->device, target, &needs);
    VkPhysicalDeviceMemoryProperties memory;
    vkGetPhysicalDeviceMemoryProperties(app->physical_device, &memory);
    VkMemoryPropertyFlags wanted =
        VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
    uint32_t type = UINT32_MAX;
    for (uint32_t i = 0; i < memory.memoryTypeCount; i++) {
        if ((needs.memoryTypeBits & (1u << i)) &&
            (memory.memoryTypes[i].propertyFlags & wanted) == wanted) {
            type = i;
            break;
        }
    }
    if (type == UINT32_MAX) {
        fprintf(stderr, "no host-visible coherent memory\n");
        exit(1);
    }
    VkMemoryAllocateInfo alloc = {
        .sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
        .allocationSize = needs.size,
        .memoryTypeIndex = type,
    };
    VkDeviceMemory backing;
    CHECK_VK(vkAllocateMemory(app->device, &alloc, NULL, &backing));
    CHECK_VK(vkBindBufferMemory(app->device, target, backing, 0));

    VkCommandPoolCreateInfo pool_info = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO,
        .queueFamilyIndex = app->queue_family,
    };
    VkCommandPool pool;
    CHECK_VK(vkCreateCommandPool(app->device, &pool_info, NULL, &pool));
    VkCommandBufferAllocateInfo cmd_info = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
        .commandPool = pool,
        .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
        .commandBufferCount = 1,
    };
    VkCommandBuffer cmd;
    CHECK_VK(vkAllocateCommandBuffers(app->device, &cmd_info, &cmd));
    VkCommandBufferBeginInfo begin = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
        .flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT,
    };
    CHECK_VK(vkBeginCommandBuffer(cmd, &begin));
    /* Surge's shader and transfer writes, made available and visible to this copy. */
    VkMemoryBarrier before = {
        .sType = VK_STRUCTURE_TYPE_MEMORY_BARRIER,
        .srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT,
        .dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT,
    };
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT,
                         VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 1, &before, 0, NULL, 0, NULL);
    uint64_t at = 0;
    for (uint32_t i = 0; i < count; i++) {
        VkBufferCopy region = {.srcOffset = sources[i].offset, .dstOffset = at, .size = sizes[i]};
        vkCmdCopyBuffer(cmd, sources[i].buffer, target, 1, &region);
        at += sizes[i];
    }
    VkMemoryBarrier after = {
        .sType = VK_STRUCTURE_TYPE_MEMORY_BARRIER,
        .srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT,
        .dstAccessMask = VK_ACCESS_HOST_READ_BIT,
    };
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_HOST_BIT, 0, 1,
                         &after, 0, NULL, 0, NULL);
    CHECK_VK(vkEndCommandBuffer(cmd));
    VkFenceCreateInfo fence_info = {.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    VkFence fence;
    CHECK_VK(vkCreateFence(app->device, &fence_info, NULL, &fence));
    VkSubmitInfo submit = {
        .sType = VK_STRUCTURE_TYPE_SUBMIT_INFO,
        .commandBufferCount = 1,
        .pCommandBuffers = &cmd,
    };
    CHECK_VK(vkQueueSubmit(app->queue, 1, &submit, fence));
    CHECK_VK(vkWaitForFences(app->device, 1, &fence, VK_TRUE, UINT64_MAX));
    void *mapped;
    CHECK_VK(vkMapMemory(app->device, backing, 0, total, 0, &mapped));
    memcpy(out, mapped, total);
    vkUnmapMemory(app->device, backing);
    vkDestroyFence(app->device, fence, NULL);
    vkDestroyCommandPool(app->device, pool, NULL);
    vkDestroyBuffer(app->device, target, NULL);
    vkFreeMemory(app->device, backing, NULL);
}

static void print_stats(const SurgeFrameStats *s) {
    printf("stats {\"frame\":%u,\"substeps\":%u,\"time\":%.17g,\"particles\":%llu,"
           "\"max_speed\":%.17g,\"max_divergence\":%.17g,\"pressure_iterations\":%llu,"
           "\"pressure_residual\":%.17g,\"pressure_unconverged\":%u,\"particles_in_solid\":%llu}\n",
           s->frame, s->substeps, s->time, (unsigned long long)s->particles, s->max_speed,
           s->max_divergence, (unsigned long long)s->pressure_iterations, s->pressure_residual,
           s->pressure_unconverged, (unsigned long long)s->particles_in_solid);
}

static int failures = 0;

/* One bad input: prints its status and message; it must be `expected`, with a message. */
static void bad(const char *name, SurgeStatus status, SurgeStatus expected) {
    const char *message = surge_last_error_message();
    printf("bad: %s %d %s\n", name, (int)status, message);
    if (status != expected || message == NULL || message[0] == '\0') {
        fprintf(stderr, "%s: status %d, expected %d\n", name, (int)status, (int)expected);
        failures++;
    }
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s SCENE.toml FRAMES\n", argv[0]);
        return 2;
    }
    const char *scene = argv[1];
    int frames = atoi(argv[2]);

    App app = {0};
    create_instance(&app);
    create_device(&app, 0);

    SurgeSimulation sim;
    CHECK_SURGE(surge_simulation_create(scene, &app.surge_instance, &app.surge_device, &sim));
    SurgeFrameStats stats;
    CHECK_SURGE(surge_simulation_stats(sim, &stats));
    print_stats(&stats);
    for (int f = 0; f < frames; f++) {
        CHECK_SURGE(surge_simulation_step(sim, &stats));
        print_stats(&stats);
    }

    /* Surge's frame has returned: the app's copy of its buffers goes on the same queue. */
    uint32_t n = 0, chunks = 0;
    CHECK_SURGE(surge_simulation_particle_count(sim, &n));
    CHECK_SURGE(surge_simulation_chunk_count(sim, &chunks));
    printf("particles %u chunks %u\n", n, chunks);
    SurgeBuffer *sources = calloc(chunks + 1, sizeof *sources);
    uint64_t *sizes = calloc(chunks + 1, sizeof *sizes);
    uint32_t regions = 0;
    for (uint32_t c = 0; c < chunks; c++) {
        SurgeParticleChunk chunk;
        CHECK_SURGE(surge_simulation_chunk(sim, c, &chunk));
        uint32_t live = n > chunk.first ? n - chunk.first : 0;
        if (live > chunk.count) live = chunk.count;
        if (live == 0) continue;
        sources[regions] = chunk.positions;
        sizes[regions] = (uint64_t)live * chunk.positions.stride;
        regions++;
    }
    CHECK_SURGE(surge_simulation_ids_buffer(sim, &sources[regions]));
    sizes[regions] = (uint64_t)n * sources[regions].stride;
    regions++;
    unsigned char *bytes = malloc((size_t)n * 20);
    copy_to_host(&app, regions, sources, sizes, bytes);
    const float *slots = (const float *)bytes;
    const uint32_t *ids = (const uint32_t *)(bytes + (size_t)n * 16);
    float *copied = calloc((size_t)n * 3, sizeof(float));
    int nan = 0;
    for (uint32_t s = 0; s < n; s++) {
        if (ids[s] >= n || slots[4 * s + 3] != 1.0f) {
            fprintf(stderr, "slot %u: id %u, w %g\n", s, ids[s], slots[4 * s + 3]);
            return 1;
        }
        for (int k = 0; k < 3; k++) {
            if (isnan(slots[4 * s + k])) nan++;
            copied[3 * ids[s] + k] = slots[4 * s + k];
        }
    }
    float *read = calloc((size_t)n * 3, sizeof(float));
    uint32_t read_count = 0;
    CHECK_SURGE(surge_simulation_read_particles(sim, read, NULL, n, &read_count));
    printf("nan %d\n", nan);
    if (read_count != n || memcmp(read, copied, (size_t)n * 3 * sizeof(float)) != 0) {
        fprintf(stderr, "the app's copy differs from surge_simulation_read_particles\n");
        return 1;
    }
    printf("copy: equal\n");

    /* The same scene on a device Surge creates itself: the same first frame. */
    SurgeSimulation own;
    CHECK_SURGE(surge_simulation_create(scene, NULL, NULL, &own));
    SurgeFrameStats own_stats;
    CHECK_SURGE(surge_simulation_step(own, &own_stats));
    printf("own ");
    print_stats(&own_stats);
    CHECK_SURGE(surge_simulation_destroy(own));

    /* An obstacle moved from code (a box beside the column, on Surge's own device). */
    const char *with_box =
        "[domain]\nsize = [0.16, 0.08, 0.04]\ncell_size = 0.01\n"
        "[[fluid]]\nmin = [0.0, 0.0, 0.0]\nmax = [0.06, 0.06, 0.04]\n"
        "[[obstacle]]\nshape = \"box\"\ncenter = [0.12, 0.02, 0.02]\nsize = [0.02, 0.02, 0.02]\n";
    SurgeSimulation boxed;
    CHECK_SURGE(surge_simulation_create_from_toml(with_box, NULL, NULL, &boxed));
    CHECK_SURGE(surge_simulation_move_obstacle(boxed, 0, (const double[3]){0.11, 0.02, 0.02},
                                               (const double[3]){0.0, 45.0, 0.0}));
    SurgeFrameStats boxed_stats;
    CHECK_SURGE(surge_simulation_step(boxed, &boxed_stats));
    printf("moved ");
    print_stats(&boxed_stats);
    CHECK_SURGE(surge_simulation_destroy(boxed));

    /* Bad input: an error status and a message each; the process goes on. */
    SurgeSimulation other;
    bad("null-scene", surge_simulation_create(NULL, NULL, NULL, &other), SURGE_STATUS_NULL_POINTER);
    bad("null-out", surge_simulation_create_from_toml("[domain]", NULL, NULL, NULL),
        SURGE_STATUS_NULL_POINTER);
    bad("null-device",
        surge_simulation_create_from_toml("[domain]", &app.surge_instance, NULL, &other),
        SURGE_STATUS_NULL_POINTER);
    bad("malformed-toml",
        surge_simulation_create_from_toml("[domain\nsize = ", &app.surge_instance,
                                          &app.surge_device, &other),
        SURGE_STATUS_INVALID_SCENE);
    bad("bad-utf8", surge_simulation_create_from_toml("\xff\xfe", NULL, NULL, &other),
        SURGE_STATUS_INVALID_UTF8);
    bad("no-obstacle",
        surge_simulation_move_obstacle(sim, 7, (const double[3]){0, 0, 0},
                                       (const double[3]){0, 0, 0}),
        SURGE_STATUS_OUT_OF_RANGE);
    bad("too-small", surge_simulation_read_particles(sim, read, NULL, 1, &read_count),
        SURGE_STATUS_BUFFER_TOO_SMALL);
    bad("no-chunk", surge_simulation_chunk(sim, chunks, &(SurgeParticleChunk){0}),
        SURGE_STATUS_OUT_OF_RANGE);
    CHECK_SURGE(surge_simulation_destroy(sim));
    bad("destroyed-step", surge_simulation_step(sim, &stats), SURGE_STATUS_INVALID_HANDLE);
    bad("destroyed-destroy", surge_simulation_destroy(sim), SURGE_STATUS_INVALID_HANDLE);
    bad("never-created", surge_simulation_particle_count((SurgeSimulation){0}, &n),
        SURGE_STATUS_INVALID_HANDLE);

    /* A device created without robustBufferAccess, which Surge needs: refused, named. */
    vkDestroyDevice(app.device, NULL);
    create_device(&app, 1);
    bad("missing-feature",
        surge_simulation_create(scene, &app.surge_instance, &app.surge_device, &other),
        SURGE_STATUS_UNSUITABLE_DEVICE);

    vkDestroyDevice(app.device, NULL);
    vkDestroyInstance(app.instance, NULL);
    free(sources);
    free(sizes);
    free(bytes);
    free(copied);
    free(read);
    printf("done, %d failures\n", failures);
    return failures == 0 ? 0 : 1;
}
